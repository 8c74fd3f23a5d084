// Internal to fusion: the voxel loop both TSDF engines run (FrameTsdf per frame set, TsdfVolume for
// the growing map). A camera's depth is first converted once to metres with its mask folded into
// the sign (PrepareDepth, which also marches the band to find the blocks the frame touches); then
// every row of a block (8 voxels along x) is projected into the camera in one AVX2 register, or in
// two SSE2 halves (the x86-64 baseline), giving per voxel whether the camera observes it, its
// truncated sdf, the pixel's depth and the pixel's index. Both kernels use the same float
// operations in the same order (no FMA), so they give bit-identical values.
#pragma once

#include <array>
#include <cstdint>
#include <cstring>
#include <vector>

#include <Eigen/Core>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define TELEMESH_TSDF_AVX2 1
#else
#define TELEMESH_TSDF_AVX2 0
#endif

#include "telemesh/core/camera.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion::internal {

// One camera, prepared for the voxel loop.
struct View {
  PinholeF K;
  Transform3f T_cam_world;
  // Depth in metres where a pixel updates voxels, its negative where it only carves free space
  // (masked out with carve_masked), 0 where it is ignored.
  const float* depth_m;
  int width, height;
};

// Step 1 of both engines for one camera: `depth_m` (resized to the image) as View::depth_m, and
// `keys` the sorted, unique keys (BlockKey) of the blocks within the truncation band of every
// pixel with a positive depth (every allocation_stride-th pixel per axis), marched as BandMarcher
// does. `chunk_keys` holds per-chunk buffers reused between calls. avx2: the AVX2 conversion
// (the CPU must have it).
void PrepareDepth(const DepthFrameInput& frame, const TsdfConfig& config, const Parallel& pool,
                  bool avx2, std::vector<std::vector<std::uint64_t>>& chunk_keys,
                  std::vector<float>& depth_m, std::vector<std::uint64_t>& keys);

Eigen::Vector3f BlockCorner(BlockIndex index, float voxel_m);

// Kinect axial noise sigma_z(z) of Nguyen, Izadi, Lovell 2012, eq. 5, in metres.
inline float DepthSigma(float z) { return 0.0012f + 0.0019f * (z - 0.4f) * (z - 0.4f); }

// Four lanes, half a row of a block along x: GCC/clang vector extensions the size of an SSE2
// register (the x86-64 baseline, no dispatch needed), with no per-voxel branches.
using F4 = float __attribute__((vector_size(16)));
using I4 = std::int32_t __attribute__((vector_size(16)));
inline constexpr F4 kLanes = {0, 1, 2, 3};
inline constexpr int kLaneCount = 4;

inline F4 Splat(float v) { return F4{} + v; }
inline F4 Select(I4 mask, F4 a, F4 b) {
  return reinterpret_cast<F4>((reinterpret_cast<I4>(a) & mask) | (reinterpret_cast<I4>(b) & ~mask));
}
inline F4 Min(F4 a, F4 b) { return Select(a < b, a, b); }
inline F4 Max(F4 a, F4 b) { return Select(a > b, a, b); }

// The observation weight per lane: 1, or internal::DepthNoiseWeight of the pixel's depth.
inline F4 NoiseWeight4(F4 d) {
  const F4 dz = d - 0.4f;
  const F4 sigma = 0.0012f + 0.0019f * dz * dz;
  constexpr float kSigmaAt1m = 0.0012f + 0.0019f * 0.36f;
  return (kSigmaAt1m * kSigmaAt1m) / (sigma * sigma);
}

// Projects the voxels of the block with lowest voxel centre `corner` (world) into `view`, row by
// row, and calls row(first_voxel, observed, t, d, pixel): per lane, whether the camera observes
// the voxel, its truncated sdf in [-1, 1], the pixel's depth and the pixel's index (0 where not
// observed). Projective sdf along the optical axis (as Open3D measures it), from the nearest
// pixel. kAdaptive: the truncation of a voxel is max(truncation_m, truncation_sigmas *
// sigma_z(d)) of its pixel's depth d. Voxel x of a row is at row_start + x * step_x, in the same
// float operations as the AVX2 kernel.
template <bool kAdaptive, typename Row>
void ProjectBlock(const View& view, const Eigen::Vector3f& corner, float voxel_m,
                  const TsdfConfig& config, Row&& row_fn) {
  const Eigen::Vector3f origin = view.T_cam_world * corner;
  const Eigen::Vector3f sx = view.T_cam_world.R.col(0) * voxel_m;
  const Eigen::Vector3f sy = view.T_cam_world.R.col(1) * voxel_m;
  const Eigen::Vector3f sz = view.T_cam_world.R.col(2) * voxel_m;
  constexpr int kHalves = kBlockSide / kLaneCount;
  std::array<F4, kHalves> lane_x, lane_y, lane_z;
  for (int h = 0; h < kHalves; ++h) {
    const F4 x = kLanes + static_cast<float>(h * kLaneCount);
    lane_x[static_cast<std::size_t>(h)] = x * sx.x();
    lane_y[static_cast<std::size_t>(h)] = x * sx.y();
    lane_z[static_cast<std::size_t>(h)] = x * sx.z();
  }
  const float trunc = config.truncation_m, inv_trunc = 1.0f / config.truncation_m;
  const float sigmas = config.truncation_sigmas;
  const float min_z = config.min_depth_m;
  const float fx = view.K.fx, fy = view.K.fy;
  // +0.5: a pixel's centre is at its integer coordinate, so floor(f + 0.5) is the nearest pixel.
  const float cx = view.K.cx + 0.5f, cy = view.K.cy + 0.5f;
  const auto w = static_cast<float>(view.width), h = static_cast<float>(view.height);
  const float* depth = view.depth_m;
  // Row (y, z) starts at (origin + y sy) + z sz, the sums formed once per y and z.
  std::array<Eigen::Vector3f, kBlockSide> at_y;
  for (int y = 0; y < kBlockSide; ++y) {
    at_y[static_cast<std::size_t>(y)] = origin + static_cast<float>(y) * sy;
  }
  for (int z = 0; z < kBlockSide; ++z) {
    const Eigen::Vector3f at_z = static_cast<float>(z) * sz;
    for (int y = 0; y < kBlockSide; ++y) {
      const Eigen::Vector3f r = at_y[static_cast<std::size_t>(y)] + at_z;
      for (int half = 0; half < kHalves; ++half) {
        const auto hs = static_cast<std::size_t>(half);
        const F4 pz = r.z() + lane_z[hs];
        const F4 px = r.x() + lane_x[hs], py = r.y() + lane_y[hs];
        I4 ok = pz > min_z;
        const F4 inv_z = Splat(1.0f) / Select(ok, pz, Splat(1.0f));
        const F4 fu = fx * px * inv_z + cx, fv = fy * py * inv_z + cy;
        ok &= (fu >= 0.0f) & (fv >= 0.0f) & (fu < w) & (fv < h);
        // The pixel index row * width + column, exact in float below FrameTsdf::kMaxPixels (SSE2
        // has no 32-bit integer multiply); lanes the camera does not see read pixel 0 and are
        // dropped.
        const F4 column =
            __builtin_convertvector(__builtin_convertvector(Select(ok, fu, F4{}), I4), F4);
        const F4 line =
            __builtin_convertvector(__builtin_convertvector(Select(ok, fv, F4{}), I4), F4);
        const I4 index = __builtin_convertvector(line * w + column, I4);
        std::array<std::int32_t, 4> at;
        std::memcpy(at.data(), &index, sizeof(at));
        F4 d = {depth[at[0]], depth[at[1]], depth[at[2]], depth[at[3]]};
        d = Select(ok, d, F4{});
        const F4 ad = reinterpret_cast<F4>(reinterpret_cast<I4>(d) & 0x7FFFFFFF);
        const F4 sdf = ad - pz;
        F4 t;
        I4 seen;
        if constexpr (kAdaptive) {
          const F4 dz = ad - 0.4f;
          const F4 tr = Max(Splat(trunc), sigmas * (0.0012f + 0.0019f * dz * dz));
          seen = (d != 0.0f) & (sdf >= -tr) & ((d > 0.0f) | (sdf >= tr));
          t = sdf / tr;
        } else {
          // Observed: valid depth, not beyond the band behind the surface, and a pixel that only
          // carves (negative) counts only in free space beyond the band in front.
          seen = (d != 0.0f) & (sdf >= -trunc) & ((d > 0.0f) | (sdf >= trunc));
          t = sdf * inv_trunc;
        }
        row_fn((z * kBlockSide + y) * kBlockSide + half * kLaneCount, seen,
               Select(t < 1.0f, t, Splat(1.0f)), ad, index & seen);
      }
    }
  }
}

#if TELEMESH_TSDF_AVX2
// The same with a whole row of a block (8 voxels) in one AVX2 register.
struct Avx2Camera {
  __m256 lane_x, lane_y, lane_z;  // voxel x of a row: row start + x * step_x
  __m256 fx, fy, cx, cy, width, height;
  __m256i width_i;
  const float* depth;
};

__attribute__((target("avx2"))) inline Avx2Camera MakeAvx2Camera(const View& v, float voxel_m) {
  const __m256 lanes = _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7);
  const Eigen::Vector3f sx = v.T_cam_world.R.col(0) * voxel_m;
  return {_mm256_mul_ps(lanes, _mm256_set1_ps(sx.x())),
          _mm256_mul_ps(lanes, _mm256_set1_ps(sx.y())),
          _mm256_mul_ps(lanes, _mm256_set1_ps(sx.z())),
          _mm256_set1_ps(v.K.fx),
          _mm256_set1_ps(v.K.fy),
          _mm256_set1_ps(v.K.cx + 0.5f),
          _mm256_set1_ps(v.K.cy + 0.5f),
          _mm256_set1_ps(static_cast<float>(v.width)),
          _mm256_set1_ps(static_cast<float>(v.height)),
          _mm256_set1_epi32(v.width),
          v.depth_m};
}

struct Avx2Row {
  __m256 seen, t, d;
  __m256i pixel;  // 0 where not observed
};

// ProjectBlock's row at start r, eight lanes.
template <bool kAdaptive>
__attribute__((target("avx2"))) inline void ProjectRowAvx2(const Avx2Camera& cam,
                                                           const Eigen::Vector3f& r,
                                                           const TsdfConfig& config, Avx2Row& out) {
  const __m256 one = _mm256_set1_ps(1.0f), zero = _mm256_setzero_ps();
  const __m256 pz = _mm256_add_ps(_mm256_set1_ps(r.z()), cam.lane_z);
  const __m256 px = _mm256_add_ps(_mm256_set1_ps(r.x()), cam.lane_x);
  const __m256 py = _mm256_add_ps(_mm256_set1_ps(r.y()), cam.lane_y);
  __m256 ok = _mm256_cmp_ps(pz, _mm256_set1_ps(config.min_depth_m), _CMP_GT_OQ);
  const __m256 inv_z = _mm256_div_ps(one, _mm256_blendv_ps(one, pz, ok));
  const __m256 fu = _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(cam.fx, px), inv_z), cam.cx);
  const __m256 fv = _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(cam.fy, py), inv_z), cam.cy);
  ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(fu, zero, _CMP_GE_OQ),
                                                     _mm256_cmp_ps(fv, zero, _CMP_GE_OQ)),
                                       _mm256_and_ps(_mm256_cmp_ps(fu, cam.width, _CMP_LT_OQ),
                                                     _mm256_cmp_ps(fv, cam.height, _CMP_LT_OQ))));
  // Truncation of the non-negative coordinates is their floor; lanes not seen read pixel 0.
  const __m256i column = _mm256_cvttps_epi32(_mm256_and_ps(ok, fu));
  const __m256i line = _mm256_cvttps_epi32(_mm256_and_ps(ok, fv));
  const __m256i index = _mm256_add_epi32(_mm256_mullo_epi32(line, cam.width_i), column);
  const __m256 d = _mm256_and_ps(ok, _mm256_i32gather_ps(cam.depth, index, 4));
  const __m256 ad = _mm256_and_ps(d, _mm256_castsi256_ps(_mm256_set1_epi32(0x7FFFFFFF)));
  const __m256 sdf = _mm256_sub_ps(ad, pz);
  __m256 trunc = _mm256_set1_ps(config.truncation_m);
  if constexpr (kAdaptive) {
    const __m256 dz = _mm256_sub_ps(ad, _mm256_set1_ps(0.4f));
    const __m256 sigma = _mm256_add_ps(
        _mm256_set1_ps(0.0012f), _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.0019f), dz), dz));
    trunc = _mm256_max_ps(trunc, _mm256_mul_ps(_mm256_set1_ps(config.truncation_sigmas), sigma));
  }
  const __m256 neg_trunc = _mm256_sub_ps(zero, trunc);
  out.seen = _mm256_and_ps(
      _mm256_and_ps(_mm256_cmp_ps(d, zero, _CMP_NEQ_UQ), _mm256_cmp_ps(sdf, neg_trunc, _CMP_GE_OQ)),
      _mm256_or_ps(_mm256_cmp_ps(d, zero, _CMP_GT_OQ), _mm256_cmp_ps(sdf, trunc, _CMP_GE_OQ)));
  if constexpr (kAdaptive) {
    out.t = _mm256_min_ps(_mm256_div_ps(sdf, trunc), one);
  } else {
    out.t = _mm256_min_ps(_mm256_mul_ps(sdf, _mm256_set1_ps(1.0f / config.truncation_m)), one);
  }
  out.d = ad;
  out.pixel = _mm256_and_si256(index, _mm256_castps_si256(out.seen));
}

// NoiseWeight4 in eight lanes.
__attribute__((target("avx2"))) inline __m256 NoiseWeightAvx2(__m256 d) {
  const __m256 dz = _mm256_sub_ps(d, _mm256_set1_ps(0.4f));
  const __m256 sigma = _mm256_add_ps(_mm256_set1_ps(0.0012f),
                                     _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.0019f), dz), dz));
  constexpr float kSigmaAt1m = 0.0012f + 0.0019f * 0.36f;
  return _mm256_div_ps(_mm256_set1_ps(kSigmaAt1m * kSigmaAt1m), _mm256_mul_ps(sigma, sigma));
}
#endif

}  // namespace telemesh::fusion::internal
