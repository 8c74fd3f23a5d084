// Internal to fusion: the blocks a depth frame's truncation band touches, shared by TsdfVolume and
// FrameTsdf so that both allocate exactly the same blocks.
#pragma once

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define TELEMESH_BAND_AVX2 1
#else
#define TELEMESH_BAND_AVX2 0
#endif

#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion::internal {

inline constexpr std::int64_t kKeyOffset = std::int64_t{1} << 20;

// BlockKey, inline for the hot loops.
inline std::uint64_t PackKey(std::int32_t x, std::int32_t y, std::int32_t z) {
  const auto part = [](std::int32_t v) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(v) + kKeyOffset) & 0x1FFFFF;
  };
  return (part(x) << 42) | (part(y) << 21) | part(z);
}

// The open-addressing block tables (linear probing) of FrameTsdf and TsdfVolume: an empty slot, and
// the first slot of a key in a table of 2^bits slots.
inline constexpr std::uint64_t kEmptyKey = ~std::uint64_t{0};  // BlockKey never sets bit 63
inline std::size_t HashSlot(std::uint64_t key, int bits) {
  return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> (64 - bits));
}

// floor(f) for |f| < 2^31, without a libm call or SSE4.1.
inline std::int32_t FloorInt(float f) {
  const auto i = static_cast<std::int32_t>(f);
  return i - (f < static_cast<float>(i) ? 1 : 0);
}

// Neighbouring pixels hit the same few blocks: a small direct-mapped table of recent keys drops
// most repeats before they reach the sort.
struct RecentKeys {
  std::array<std::uint64_t, 1024> slot;
  RecentKeys() { slot.fill(~std::uint64_t{0}); }
  void Add(std::uint64_t key, std::vector<std::uint64_t>& keys) {
    std::uint64_t& s = slot[(key * 0x9E3779B97F4A7C15ull) >> 54];
    if (s != key) {
      s = key;
      keys.push_back(key);
    }
  }
};

// Marches pixel rays through the truncation band, sampled at half a block, in block units.
class BandMarcher {
 public:
  BandMarcher(const DepthFrameInput& frame, const TsdfConfig& config)
      : K_(PinholeF::From(frame.intrinsics)),
        trunc_(config.truncation_m),
        sigmas_(config.truncation_sigmas),
        half_block_m_(0.5f * config.voxel_m * static_cast<float>(kBlockSide)) {
    const Transform3f T_world_cam = frame.T_world_cam.cast<float>();
    const float inv_block_m = 1.0f / (config.voxel_m * static_cast<float>(kBlockSide));
    inv_fx_ = 1.0f / K_.fx;
    inv_fy_ = 1.0f / K_.fy;
    col0_ = T_world_cam.R.col(0) * inv_block_m;
    col1_ = T_world_cam.R.col(1) * inv_block_m;
    col2_ = T_world_cam.R.col(2) * inv_block_m;
    origin_ = T_world_cam.t * inv_block_m;
  }
  // The part of the rays of row v shared by its pixels.
  Eigen::Vector3f RowDir(int v) const {
    return col1_ * ((static_cast<float>(v) - K_.cy) * inv_fy_) + col2_;
  }
  // The truncation at depth z: truncation_m, or with truncation_sigmas > 0 at least that many
  // sigma_z(z) of the Kinect noise model (Nguyen et al. 2012, eq. 5).
  float Truncation(float z) const {
    if (sigmas_ <= 0) return trunc_;
    const float dz = z - 0.4f;
    return std::max(trunc_, sigmas_ * (0.0012f + 0.0019f * dz * dz));
  }
  // The blocks along the band [z - trunc, z + trunc] of pixel (u, v) (row_dir = RowDir(v)), depth
  // z in metres: p(s) = origin + s * dir, one multiply-add per axis per sample.
  void March(int u, const Eigen::Vector3f& row_dir, float z, RecentKeys& recent,
             std::vector<std::uint64_t>& keys) const {
    const Eigen::Vector3f dir = col0_ * ((static_cast<float>(u) - K_.cx) * inv_fx_) + row_dir;
    const float trunc = Truncation(z);
    const float s_end = z + trunc;
    for (float s = std::max(z - trunc, 1e-3f);; s += half_block_m_) {
      const float si = std::min(s, s_end);
      recent.Add(PackKey(FloorInt(origin_.x() + si * dir.x()), FloorInt(origin_.y() + si * dir.y()),
                         FloorInt(origin_.z() + si * dir.z())),
                 keys);
      if (si >= s_end) break;
    }
  }
  // March for pixels (u[i], depth z[i]), i < n <= 4, of one row: the same samples in the same
  // float operations (so the same keys), four pixels in SSE2 lanes.
  void March4(const int* u, const float* z, int n, const Eigen::Vector3f& row_dir,
              RecentKeys& recent, std::vector<std::uint64_t>& keys) const {
#if defined(__SSE2__)
    alignas(16) float a[4], depth[4];
    for (int i = 0; i < 4; ++i) {
      const int k = i < n ? i : 0;  // idle lanes repeat pixel 0 and emit nothing
      a[i] = (static_cast<float>(u[k]) - K_.cx) * inv_fx_;
      depth[i] = z[k];
    }
    const __m128 av = _mm_load_ps(a), zv = _mm_load_ps(depth);
    const __m128 dx = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(col0_.x()), av), _mm_set1_ps(row_dir.x()));
    const __m128 dy = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(col0_.y()), av), _mm_set1_ps(row_dir.y()));
    const __m128 dz = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(col0_.z()), av), _mm_set1_ps(row_dir.z()));
    __m128 trunc = _mm_set1_ps(trunc_);
    if (sigmas_ > 0) {  // Truncation(z) per lane, the same operations
      const __m128 off = _mm_sub_ps(zv, _mm_set1_ps(0.4f));
      trunc = _mm_max_ps(
          trunc, _mm_mul_ps(_mm_set1_ps(sigmas_),
                            _mm_add_ps(_mm_set1_ps(0.0012f),
                                       _mm_mul_ps(_mm_mul_ps(_mm_set1_ps(0.0019f), off), off))));
    }
    const __m128 s_end = _mm_add_ps(zv, trunc);
    __m128 s = _mm_max_ps(_mm_sub_ps(zv, trunc), _mm_set1_ps(1e-3f));
    const __m128 ox = _mm_set1_ps(origin_.x()), oy = _mm_set1_ps(origin_.y()),
                 oz = _mm_set1_ps(origin_.z()), half = _mm_set1_ps(half_block_m_);
    const __m128i offset = _mm_set1_epi32(static_cast<std::int32_t>(kKeyOffset)),
                  bits = _mm_set1_epi32(0x1FFFFF);
    // floor(f) as FloorInt: truncate, minus one where that rounded up; then PackKey's 21 bits.
    const auto part = [&](__m128 f) {
      const __m128i i = _mm_cvttps_epi32(f);
      const __m128i fl = _mm_add_epi32(i, _mm_castps_si128(_mm_cmplt_ps(f, _mm_cvtepi32_ps(i))));
      return _mm_and_si128(_mm_add_epi32(fl, offset), bits);
    };
    unsigned live = (1u << n) - 1;
    while (live != 0) {
      const __m128 si = _mm_min_ps(s, s_end);
      const __m128i bx = part(_mm_add_ps(ox, _mm_mul_ps(si, dx)));
      const __m128i by = part(_mm_add_ps(oy, _mm_mul_ps(si, dy)));
      const __m128i bz = part(_mm_add_ps(oz, _mm_mul_ps(si, dz)));
      // Neighbouring pixels mostly meet the same block at the same step: a lane whose block is
      // the one its left neighbour emits in this step adds nothing.
      const __m128i same = _mm_and_si128(_mm_and_si128(_mm_cmpeq_epi32(bx, _mm_slli_si128(bx, 4)),
                                                       _mm_cmpeq_epi32(by, _mm_slli_si128(by, 4))),
                                         _mm_cmpeq_epi32(bz, _mm_slli_si128(bz, 4)));
      const unsigned repeat =
          static_cast<unsigned>(_mm_movemask_ps(_mm_castsi128_ps(same))) & (live << 1) & 0xEu;
      alignas(16) std::uint32_t px[4], py[4], pz[4];
      _mm_store_si128(reinterpret_cast<__m128i*>(px), bx);
      _mm_store_si128(reinterpret_cast<__m128i*>(py), by);
      _mm_store_si128(reinterpret_cast<__m128i*>(pz), bz);
      for (unsigned l = live & ~repeat; l != 0; l &= l - 1) {
        const int i = std::countr_zero(l);
        recent.Add((std::uint64_t{px[i]} << 42) | (std::uint64_t{py[i]} << 21) | pz[i], keys);
      }
      live &= ~static_cast<unsigned>(_mm_movemask_ps(_mm_cmpge_ps(si, s_end)));
      s = _mm_add_ps(s, half);
    }
#else
    for (int i = 0; i < n; ++i) {
      March(u[i], row_dir, z[i], recent, keys);
    }
#endif
  }

#if TELEMESH_BAND_AVX2
  // March4 for up to eight pixels in AVX2 lanes (the CPU must have AVX2): the same samples in the
  // same float operations (no FMA; floor is exact in both), so the same keys.
  __attribute__((target("avx2"))) void March8(const int* u, const float* z, int n,
                                              const Eigen::Vector3f& row_dir, RecentKeys& recent,
                                              std::vector<std::uint64_t>& keys) const {
    alignas(32) float a[8], depth[8];
    for (int i = 0; i < 8; ++i) {
      const int k = i < n ? i : 0;  // idle lanes repeat pixel 0 and emit nothing
      a[i] = (static_cast<float>(u[k]) - K_.cx) * inv_fx_;
      depth[i] = z[k];
    }
    const __m256 av = _mm256_load_ps(a), zv = _mm256_load_ps(depth);
    const __m256 dx =
        _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(col0_.x()), av), _mm256_set1_ps(row_dir.x()));
    const __m256 dy =
        _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(col0_.y()), av), _mm256_set1_ps(row_dir.y()));
    const __m256 dz =
        _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(col0_.z()), av), _mm256_set1_ps(row_dir.z()));
    __m256 trunc = _mm256_set1_ps(trunc_);
    if (sigmas_ > 0) {  // Truncation(z) per lane, the same operations
      const __m256 off = _mm256_sub_ps(zv, _mm256_set1_ps(0.4f));
      trunc = _mm256_max_ps(
          trunc,
          _mm256_mul_ps(
              _mm256_set1_ps(sigmas_),
              _mm256_add_ps(_mm256_set1_ps(0.0012f),
                            _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.0019f), off), off))));
    }
    const __m256 s_end = _mm256_add_ps(zv, trunc);
    __m256 s = _mm256_max_ps(_mm256_sub_ps(zv, trunc), _mm256_set1_ps(1e-3f));
    const __m256 ox = _mm256_set1_ps(origin_.x()), oy = _mm256_set1_ps(origin_.y()),
                 oz = _mm256_set1_ps(origin_.z()), half = _mm256_set1_ps(half_block_m_);
    const __m256i offset = _mm256_set1_epi32(static_cast<std::int32_t>(kKeyOffset)),
                  bits = _mm256_set1_epi32(0x1FFFFF);
    const __m256i left = _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6);
    unsigned live = (1u << n) - 1;
    while (live != 0) {
      const __m256 si = _mm256_min_ps(s, s_end);
      const __m256i bx = Part8(_mm256_add_ps(ox, _mm256_mul_ps(si, dx)), offset, bits);
      const __m256i by = Part8(_mm256_add_ps(oy, _mm256_mul_ps(si, dy)), offset, bits);
      const __m256i bz = Part8(_mm256_add_ps(oz, _mm256_mul_ps(si, dz)), offset, bits);
      // A lane whose block is the one its left neighbour emits in this step adds nothing.
      const __m256i same = _mm256_and_si256(
          _mm256_and_si256(_mm256_cmpeq_epi32(bx, _mm256_permutevar8x32_epi32(bx, left)),
                           _mm256_cmpeq_epi32(by, _mm256_permutevar8x32_epi32(by, left))),
          _mm256_cmpeq_epi32(bz, _mm256_permutevar8x32_epi32(bz, left)));
      const unsigned repeat = static_cast<unsigned>(_mm256_movemask_ps(_mm256_castsi256_ps(same))) &
                              (live << 1) & 0xFEu;
      alignas(32) std::uint32_t px[8], py[8], pz[8];
      _mm256_store_si256(reinterpret_cast<__m256i*>(px), bx);
      _mm256_store_si256(reinterpret_cast<__m256i*>(py), by);
      _mm256_store_si256(reinterpret_cast<__m256i*>(pz), bz);
      for (unsigned l = live & ~repeat; l != 0; l &= l - 1) {
        const int i = std::countr_zero(l);
        recent.Add((std::uint64_t{px[i]} << 42) | (std::uint64_t{py[i]} << 21) | pz[i], keys);
      }
      live &= ~static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(si, s_end, _CMP_GE_OQ)));
      s = _mm256_add_ps(s, half);
    }
  }
#endif

 private:
#if TELEMESH_BAND_AVX2
  // floor(f), then PackKey's 21 bits of the coordinate, per lane.
  __attribute__((target("avx2"))) static __m256i Part8(__m256 f, __m256i offset, __m256i bits) {
    return _mm256_and_si256(_mm256_add_epi32(_mm256_cvttps_epi32(_mm256_floor_ps(f)), offset),
                            bits);
  }
#endif
  PinholeF K_;
  float trunc_, sigmas_, half_block_m_, inv_fx_ = 0, inv_fy_ = 0;
  Eigen::Vector3f col0_, col1_, col2_, origin_;
};

// The chunks' keys, sorted and unique.
void SortUnique(const std::vector<std::vector<std::uint64_t>>& chunk_keys,
                std::vector<std::uint64_t>& keys);

// The block index of a key made by BlockKey.
BlockIndex IndexFromKey(std::uint64_t key);

// Kinect axial noise, Nguyen, Izadi, Lovell 2012, eq. 5, as a weight normalised to 1 at 1 m.
inline float DepthNoiseWeight(float z) {
  const float sigma = 0.0012f + 0.0019f * (z - 0.4f) * (z - 0.4f);
  constexpr float kSigmaAt1m = 0.0012f + 0.0019f * 0.36f;
  return (kSigmaAt1m * kSigmaAt1m) / (sigma * sigma);
}

}  // namespace telemesh::fusion::internal
