// Counter-based random numbers for the simulator: every draw is a pure function of (seed, frame,
// camera, pixel, stream), so output is byte-identical for any thread count or evaluation order.
#pragma once

#include <cmath>
#include <cstdint>

namespace telemesh::sim {

// SplitMix64 finalizer (Steele, Lea & Flood 2014): a bijective 64-bit mix, good enough as a hash of
// a counter.
inline std::uint64_t Mix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// A key for one (seed, frame, camera, stream) combination; per-pixel draws hash the key with the
// pixel index.
inline std::uint64_t StreamKey(std::uint64_t seed, std::int64_t frame, std::uint32_t camera,
                               std::uint32_t stream) {
  std::uint64_t k = Mix64(seed ^ 0x7E1E3E5Bull);
  k = Mix64(k ^ static_cast<std::uint64_t>(frame));
  k = Mix64(k ^ (static_cast<std::uint64_t>(camera) << 32) ^ stream);
  return k;
}

// Uniform in [0, 1) from the top 24 bits of a hash.
inline float Uniform01(std::uint64_t h) {
  return static_cast<float>(h >> 40) * (1.0f / 16777216.0f);
}

// Unit-variance, zero-mean, approximately Gaussian: the Irwin–Hall sum of four 16-bit uniforms,
// rescaled. Its standard deviation is exact (which the noise tests check); tails stop at ±3.46 σ.
// Much cheaper than Box–Muller.
inline float Gauss(std::uint64_t h) {
  const float s = static_cast<float>(h & 0xFFFF) + static_cast<float>((h >> 16) & 0xFFFF) +
                  static_cast<float>((h >> 32) & 0xFFFF) + static_cast<float>(h >> 48);
  // Each uniform (k + 0.5)/65536 has variance (1 - 2^-32)/12 ~ 1/12; the sum of four has variance
  // 1/3.
  constexpr float kScale = 1.7320508f / 65536.0f;  // sqrt(3) / 65536
  return (s + 2.0f - 2.0f * 65536.0f) * kScale;
}

// Unit-variance, zero-mean triangular noise from 32 bits (the sum of two 16-bit uniforms, rescaled
// by sqrt(6)): half a hash per draw, for colour sensor noise where the shape of the tails does not
// matter.
inline float Triangular(std::uint32_t h) {
  const float s = static_cast<float>(h & 0xFFFF) + static_cast<float>(h >> 16);
  constexpr float kScale = 2.4494897f / 65536.0f;  // sqrt(6) / 65536
  return (s + 1.0f - 65536.0f) * kScale;
}

// A 32-bit integer hash (xorshift-multiply, two rounds; constants from Wellons' hash search): cheap
// where a 64-bit mix per pixel is too much.
inline std::uint32_t Hash32(std::uint32_t x) {
  x ^= x >> 16;
  x *= 0x7FEB352Du;
  x ^= x >> 15;
  x *= 0x846CA68Bu;
  return x ^ (x >> 16);
}

// The inverse CDF of the unit-variance triangular distribution (support +-sqrt(6)) at p in (0, 1):
// Triangular's distribution, for tables indexed by a uniform hash.
inline float TriangularQuantile(float p) {
  constexpr float kA = 2.4494897f;  // sqrt(6)
  return p < 0.5f ? kA * (std::sqrt(2.0f * p) - 1.0f) : kA * (1.0f - std::sqrt(2.0f * (1.0f - p)));
}

// floor() for floats that fit an int, without a libm call on baseline x86-64.
inline int FastFloor(float x) {
  const int i = static_cast<int>(x);
  return i - (x < static_cast<float>(i) ? 1 : 0);
}

}  // namespace telemesh::sim
