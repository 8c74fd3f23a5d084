// Uplink message decoder (header, poses, Lidar codec section, JPEG images) on arbitrary bytes.
#include <cstddef>
#include <cstdint>

#include "telemesh/fleet/uplink.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto frame = telemesh::fleet::DecodeUplink({data, size});
  if (frame) (void)telemesh::fleet::EncodeUplink(*frame);
  return 0;
}
