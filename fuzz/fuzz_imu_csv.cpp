// The rig folder's imu.csv parser on arbitrary text.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "telemesh/io/rig_folder.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  (void)telemesh::io::ParseImuCsv(std::string_view(reinterpret_cast<const char*>(data), size),
                                  "fuzz");
  return 0;
}
