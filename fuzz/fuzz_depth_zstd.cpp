// zstd depth decoder (.depth.zst: header checks, then zstd and the median predictor) on arbitrary
// bytes, into a fresh image and into a reused one; a successful decode must re-encode to the same
// pixels.
#include <cstddef>
#include <cstdint>

#include "telemesh/io/depth_zstd.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static telemesh::Image<std::uint16_t> reused(7, 5);
  static std::vector<std::uint8_t> scratch;
  telemesh::io::DepthZstdHeader hd;
  auto r = telemesh::io::DecodeDepthZstd({data, size}, &hd);
  const auto st = telemesh::io::DecodeDepthZstdInto({data, size}, reused, scratch);
  if (r.has_value() != st.has_value()) __builtin_trap();
  if (!r) return 0;
  if (!(*r == reused)) __builtin_trap();
  auto again = telemesh::io::EncodeDepthZstd(r->view(), hd.units_per_m);
  if (!again) __builtin_trap();
  auto back = telemesh::io::DecodeDepthZstd(*again);
  if (!back || !(*back == *r)) __builtin_trap();
  return 0;
}
