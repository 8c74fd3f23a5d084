// TUM, Redwood .log and KITTI pose parsers on arbitrary text.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "telemesh/io/trajectory.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)telemesh::io::ParseTumTrajectory(text, "fuzz");
  (void)telemesh::io::ParseRedwoodLog(text, "fuzz");
  (void)telemesh::io::ParseKittiPoses(text, "fuzz");
  return 0;
}
