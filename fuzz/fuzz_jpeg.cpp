// JPEG decoder (TurboJPEG behind telemesh's size limit) on arbitrary bytes, into a reused image.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/image_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static telemesh::ColorImage reused;
  (void)telemesh::io::DecodeJpegInto({data, size}, reused);
  return 0;
}
