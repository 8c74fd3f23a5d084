// Per-frame OpenCV XML camera parser (uva_kinect_person_360 layout) on arbitrary text.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "telemesh/io/datasets.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto r = telemesh::io::ParseOpenCvCameraXml(
      std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.xml");
  (void)r;
  return 0;
}
