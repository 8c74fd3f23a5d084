// rig.json parser on arbitrary text; a parsed rig must serialize and parse back.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "telemesh/io/rig_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto r = telemesh::io::ParseRigJson(text, "fuzz.json");
  if (r) {
    auto again = telemesh::io::ParseRigJson(telemesh::io::RigToJson(*r), "again.json");
    if (!again) __builtin_trap();
  }
  return 0;
}
