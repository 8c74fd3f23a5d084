// Azure Kinect factory-calibration JSON parser on arbitrary text.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "telemesh/io/azure_kinect.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)telemesh::io::ParseAzureKinectCalibration(text, 640, 576, 1280, 720, "fuzz.json");
  return 0;
}
