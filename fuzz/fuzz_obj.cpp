// OBJ parser on arbitrary text: a parsed mesh must validate (indices in range).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "telemesh/io/obj.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto r = telemesh::io::ParseObj(std::string_view(reinterpret_cast<const char*>(data), size),
                                  "fuzz.obj");
  if (r && !r->mesh.Validate()) __builtin_trap();
  return 0;
}
