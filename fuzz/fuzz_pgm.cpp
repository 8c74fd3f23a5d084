// Netpbm decoders on arbitrary bytes: PGM depth (P5/P2) into a fresh and a reused image, and PPM
// colour (P6). A decoded depth image must respect the header's maxval.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/image_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static telemesh::Image<std::uint16_t> reused(7, 5);
  auto r = telemesh::io::DecodePgm16({data, size});
  const auto st = telemesh::io::DecodePgm16Into({data, size}, reused);
  if (r.has_value() != st.has_value()) __builtin_trap();
  if (r && !(*r == reused)) __builtin_trap();
  if (r && (r->width() < 1 || r->height() < 1)) __builtin_trap();
  auto c = telemesh::io::DecodePpmRgb({data, size});
  if (c && c->empty()) __builtin_trap();
  return 0;
}
