// 16-bit depth PNG decoder (libpng behind telemesh's limits) on arbitrary bytes, both into a fresh
// image and into a reused one (the per-frame path of the dataset sources).
#include <cstddef>
#include <cstdint>

#include "telemesh/io/image_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static telemesh::Image<std::uint16_t> reused(7, 5);
  auto r = telemesh::io::DecodePngGray16({data, size});
  const auto st = telemesh::io::DecodePngGray16Into({data, size}, reused);
  if (r.has_value() != st.has_value()) __builtin_trap();
  if (r && !(*r == reused)) __builtin_trap();
  return 0;
}
