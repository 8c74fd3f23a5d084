// 16-bit depth PNG decoder (libpng behind telemesh's limits) on arbitrary bytes.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/image_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto r = telemesh::io::DecodePngGray16({data, size});
  (void)r;
  return 0;
}
