// TIFF decoders (libtiff behind telemesh's checks) on arbitrary bytes: 16-bit depth into a fresh
// image and into a reused one (the per-frame path of the dataset sources), and 8-bit colour.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/image_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static telemesh::Image<std::uint16_t> reused(7, 5);
  static telemesh::ColorImage reused_rgb(3, 2);
  auto r = telemesh::io::DecodeTiffGray16({data, size});
  const auto st = telemesh::io::DecodeTiffGray16Into({data, size}, reused);
  if (r.has_value() != st.has_value()) __builtin_trap();
  if (r && !(*r == reused)) __builtin_trap();
  auto c = telemesh::io::DecodeTiffRgb({data, size});
  const auto cst = telemesh::io::DecodeTiffRgbInto({data, size}, reused_rgb);
  if (c.has_value() != cst.has_value()) __builtin_trap();
  if (c && !(*c == reused_rgb)) __builtin_trap();
  return 0;
}
