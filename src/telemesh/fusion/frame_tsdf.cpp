#include "telemesh/fusion/frame_tsdf.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define TELEMESH_FRAME_TSDF_AVX2 1
#else
#define TELEMESH_FRAME_TSDF_AVX2 0
#endif

#include <fmt/format.h>

#include "telemesh/core/cpu_features.hpp"
#include "telemesh/fusion/band_blocks.hpp"

namespace telemesh::fusion {
namespace {

constexpr std::uint64_t kEmptyKey = ~std::uint64_t{0};  // BlockKey never sets bit 63

std::size_t HashSlot(std::uint64_t key, int bits) {
  return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> (64 - bits));
}

// One camera, prepared for the voxel loop.
struct View {
  PinholeF K;
  Transform3f T_cam_world;
  const float* depth_m;  // see FrameTsdf::depth_m_
  int width, height;
};

// Four lanes, half a row of a block along x: GCC/clang vector extensions the size of an SSE2
// register (the x86-64 baseline, no dispatch needed), with no per-voxel branches.
using F4 = float __attribute__((vector_size(16)));
using I4 = std::int32_t __attribute__((vector_size(16)));
constexpr F4 kLanes = {0, 1, 2, 3};
constexpr int kLaneCount = 4;

F4 Splat(float v) { return F4{} + v; }
F4 Select(I4 mask, F4 a, F4 b) {
  return reinterpret_cast<F4>((reinterpret_cast<I4>(a) & mask) | (reinterpret_cast<I4>(b) & ~mask));
}

// Projects the voxels of the block with lowest voxel centre `corner` (world) into `view`, row by
// row, and calls row(first_voxel, observed, t, d): per lane, whether the camera observes the voxel,
// its truncated sdf in [-1, 1] and the pixel's depth. Projective sdf along the optical axis, as
// TsdfVolume::Integrate (and Open3D) measure it, with the same nearest pixel and the same tests.
// Voxel x of a row is at row_start + x * step_x, in the same float operations as the AVX2 kernel.
template <typename Row>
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
        // The pixel index row * width + column, exact in float below kMaxPixels (SSE2 has no
        // 32-bit integer multiply); lanes the camera does not see read pixel 0 and are dropped.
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
        // Observed: valid depth, not beyond the band behind the surface, and a pixel that only
        // carves (negative) counts only in free space beyond the band in front.
        const I4 seen = (d != 0.0f) & (sdf >= -trunc) & ((d > 0.0f) | (sdf >= trunc));
        const F4 t = sdf * inv_trunc;
        row_fn((z * kBlockSide + y) * kBlockSide + half * kLaneCount, seen,
               Select(t < 1.0f, t, Splat(1.0f)), ad);
      }
    }
  }
}

// What the voxel loop reads: the cameras, the blocks and which cameras touch each.
struct FuseJob {
  const View* views;
  const TsdfConfig* config;
  FrameTsdfBlock* blocks;
  const std::uint64_t* cameras;
  bool noise_weight;
};

Eigen::Vector3f BlockCorner(BlockIndex index, float voxel_m) {
  return {static_cast<float>(index.x * kBlockSide) * voxel_m,
          static_cast<float>(index.y * kBlockSide) * voxel_m,
          static_cast<float>(index.z * kBlockSide) * voxel_m};
}

// Blocks [b, e) with SSE2 lanes: each camera whose band touches a block projects its voxels, and
// the weighted average of their truncated sdfs is the voxel's value (Curless & Levoy 1996,
// eq. 1-2).
void FuseBlocksSse2(const FuseJob& job, std::size_t b, std::size_t e) {
  const float voxel_m = job.config->voxel_m;
  std::array<float, kBlockVoxels> sum_wt, sum_w;
  for (std::size_t i = b; i < e; ++i) {
    FrameTsdfBlock& block = job.blocks[i];
    const Eigen::Vector3f corner = BlockCorner(block.index, voxel_m);
    std::uint64_t cams = job.cameras[i];
    float* out = block.tsdf.data();
    if ((cams & (cams - 1)) == 0) {
      // One camera: its value is the average, whatever its weight.
      ProjectBlock(job.views[std::countr_zero(cams)], corner, voxel_m, *job.config,
                   [&](int v, I4 seen, F4 t, F4) {
                     const F4 value = Select(seen, t, Splat(FrameTsdfBlock::kUnobserved));
                     std::memcpy(out + v, &value, sizeof(value));
                   });
      continue;
    }
    sum_wt.fill(0.0f);
    sum_w.fill(0.0f);
    for (; cams != 0; cams &= cams - 1) {
      const View& view = job.views[std::countr_zero(cams)];
      ProjectBlock(view, corner, voxel_m, *job.config, [&](int v, I4 seen, F4 t, F4 d) {
        F4 w = Splat(1.0f);
        if (job.noise_weight) {
          // internal::DepthNoiseWeight, per lane.
          const F4 dz = d - 0.4f;
          const F4 sigma = 0.0012f + 0.0019f * dz * dz;
          constexpr float kSigmaAt1m = 0.0012f + 0.0019f * 0.36f;
          w = (kSigmaAt1m * kSigmaAt1m) / (sigma * sigma);
        }
        w = Select(seen, w, F4{});
        F4 swt, sw;
        std::memcpy(&swt, sum_wt.data() + v, sizeof(swt));
        std::memcpy(&sw, sum_w.data() + v, sizeof(sw));
        swt += w * t;
        sw += w;
        std::memcpy(sum_wt.data() + v, &swt, sizeof(swt));
        std::memcpy(sum_w.data() + v, &sw, sizeof(sw));
      });
    }
    for (std::size_t v = 0; v < kBlockVoxels; ++v) {
      out[v] = sum_w[v] > 0 ? sum_wt[v] / sum_w[v] : FrameTsdfBlock::kUnobserved;
    }
  }
}

#if TELEMESH_FRAME_TSDF_AVX2
// The same with a whole row of a block (8 voxels) in one AVX2 register, every camera of the block
// accumulated in registers row by row. The operations and their order are ProjectBlock's and
// FuseBlocksSse2's (no FMA), so the volume is bit-identical.
struct Avx2Camera {
  __m256 lane_x, lane_y, lane_z;  // voxel x of a row: row start + x * step_x
  __m256 fx, fy, cx, cy, width, height;
  __m256i width_i;
  const float* depth;
};

struct Avx2Row {
  __m256 seen, t, d;
};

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
  const __m256 trunc = _mm256_set1_ps(config.truncation_m);
  const __m256 neg_trunc = _mm256_set1_ps(-config.truncation_m);
  out.seen = _mm256_and_ps(
      _mm256_and_ps(_mm256_cmp_ps(d, zero, _CMP_NEQ_UQ), _mm256_cmp_ps(sdf, neg_trunc, _CMP_GE_OQ)),
      _mm256_or_ps(_mm256_cmp_ps(d, zero, _CMP_GT_OQ), _mm256_cmp_ps(sdf, trunc, _CMP_GE_OQ)));
  out.t = _mm256_min_ps(_mm256_mul_ps(sdf, _mm256_set1_ps(1.0f / config.truncation_m)), one);
  out.d = ad;
}

// Step 1's conversion of depth to metres with the mask's sign and the depth range (the SSE2 loop in
// Fuse, the same operations) for pixels [0, 16 groups) of a row, sixteen at a time; bit i of
// kept[g] set when pixel 16 g + i keeps a positive depth.
__attribute__((target("avx2"))) void ConvertRowAvx2(const std::uint16_t* row, const std::uint8_t* m,
                                                    float* o, int groups, float to_m, float min_z,
                                                    float max_z, float rejected,
                                                    std::uint16_t* kept) {
  const __m256 scale = _mm256_set1_ps(to_m), lo_z = _mm256_set1_ps(min_z),
               hi_z = _mm256_set1_ps(max_z), reject = _mm256_set1_ps(rejected),
               zero = _mm256_setzero_ps();
  for (int g = 0; g < groups; ++g) {
    unsigned bits = 0;
    for (int h = 0; h < 2; ++h) {
      const int u = 16 * g + 8 * h;
      const __m256 d = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(_mm_loadu_si128(
                                         reinterpret_cast<const __m128i*>(row + u)))),
                                     scale);
      __m256 drop = zero;  // all ones where the mask rejects
      if (m != nullptr) {
        drop = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
            _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(m + u))),
            _mm256_setzero_si256()));
      }
      const __m256 valid =
          _mm256_and_ps(_mm256_cmp_ps(d, lo_z, _CMP_GE_OQ), _mm256_cmp_ps(d, hi_z, _CMP_LE_OQ));
      const __m256 signed_d =
          _mm256_or_ps(_mm256_andnot_ps(drop, d), _mm256_and_ps(drop, _mm256_mul_ps(d, reject)));
      const __m256 value = _mm256_and_ps(valid, signed_d);
      _mm256_storeu_ps(o + u, value);
      bits |= static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(value, zero, _CMP_GT_OQ)))
              << (8 * h);
    }
    kept[g] = static_cast<std::uint16_t>(bits);
  }
}

__attribute__((target("avx2"))) void FuseBlocksAvx2(const FuseJob& job, std::size_t num_views,
                                                    std::size_t b, std::size_t e) {
  const TsdfConfig& config = *job.config;
  const float voxel_m = config.voxel_m;
  std::array<Avx2Camera, FrameTsdf::kMaxCameras> cams;
  std::array<Eigen::Vector3f, FrameTsdf::kMaxCameras> step_y, step_z;
  const __m256 lanes = _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7);
  for (std::size_t c = 0; c < num_views; ++c) {
    const View& v = job.views[c];
    const Eigen::Vector3f sx = v.T_cam_world.R.col(0) * voxel_m;
    step_y[c] = v.T_cam_world.R.col(1) * voxel_m;
    step_z[c] = v.T_cam_world.R.col(2) * voxel_m;
    cams[c] = {_mm256_mul_ps(lanes, _mm256_set1_ps(sx.x())),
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
  const __m256 unobserved = _mm256_set1_ps(FrameTsdfBlock::kUnobserved);
  const __m256 zero = _mm256_setzero_ps();
  std::array<std::uint8_t, FrameTsdf::kMaxCameras> block_cams;
  // Per camera of the block: row (y, z) starts at at_y[y] + z step_z, as in ProjectBlock.
  std::array<std::array<Eigen::Vector3f, kBlockSide>, FrameTsdf::kMaxCameras> at_y;
  std::array<Eigen::Vector3f, FrameTsdf::kMaxCameras> at_z;
  for (std::size_t i = b; i < e; ++i) {
    FrameTsdfBlock& block = job.blocks[i];
    const Eigen::Vector3f corner = BlockCorner(block.index, voxel_m);
    std::size_t n = 0;
    for (std::uint64_t m = job.cameras[i]; m != 0; m &= m - 1) {
      const auto c = static_cast<std::uint8_t>(std::countr_zero(m));
      block_cams[n] = c;
      const Eigen::Vector3f origin = job.views[c].T_cam_world * corner;
      for (int y = 0; y < kBlockSide; ++y) {
        at_y[n][static_cast<std::size_t>(y)] = origin + static_cast<float>(y) * step_y[c];
      }
      ++n;
    }
    float* out = block.tsdf.data();
    for (int z = 0; z < kBlockSide; ++z) {
      for (std::size_t k = 0; k < n; ++k) at_z[k] = static_cast<float>(z) * step_z[block_cams[k]];
      for (int y = 0; y < kBlockSide; ++y) {
        float* row = out + (z * kBlockSide + y) * kBlockSide;
        Avx2Row p;
        if (n == 1) {
          const Eigen::Vector3f r = at_y[0][static_cast<std::size_t>(y)] + at_z[0];
          ProjectRowAvx2(cams[block_cams[0]], r, config, p);
          _mm256_storeu_ps(row, _mm256_blendv_ps(unobserved, p.t, p.seen));
          continue;
        }
        __m256 swt = zero, sw = zero;
        for (std::size_t k = 0; k < n; ++k) {
          const Eigen::Vector3f r = at_y[k][static_cast<std::size_t>(y)] + at_z[k];
          ProjectRowAvx2(cams[block_cams[k]], r, config, p);
          __m256 w = _mm256_set1_ps(1.0f);
          if (job.noise_weight) {
            // internal::DepthNoiseWeight, per lane.
            const __m256 dz = _mm256_sub_ps(p.d, _mm256_set1_ps(0.4f));
            const __m256 sigma =
                _mm256_add_ps(_mm256_set1_ps(0.0012f),
                              _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.0019f), dz), dz));
            constexpr float kSigmaAt1m = 0.0012f + 0.0019f * 0.36f;
            w = _mm256_div_ps(_mm256_set1_ps(kSigmaAt1m * kSigmaAt1m), _mm256_mul_ps(sigma, sigma));
          }
          w = _mm256_and_ps(p.seen, w);
          swt = _mm256_add_ps(swt, _mm256_mul_ps(w, p.t));
          sw = _mm256_add_ps(sw, w);
        }
        _mm256_storeu_ps(row, _mm256_blendv_ps(unobserved, _mm256_div_ps(swt, sw),
                                               _mm256_cmp_ps(sw, zero, _CMP_GT_OQ)));
      }
    }
  }
}
#endif

}  // namespace

FrameTsdf::FrameTsdf(const TsdfConfig& config) : config_(config) {}

FrameTsdfKernel FrameTsdf::kernel() const {
  return kernel_ != FrameTsdfKernel::kSse2 && TELEMESH_FRAME_TSDF_AVX2 != 0 && CpuHasAvx2()
             ? FrameTsdfKernel::kAvx2
             : FrameTsdfKernel::kSse2;
}

std::int32_t FrameTsdf::Find(BlockIndex index) const {
  if (table_bits_ == 0) return -1;
  const std::uint64_t key = BlockKey(index);
  const std::size_t mask = table_keys_.size() - 1;
  for (std::size_t s = HashSlot(key, table_bits_);; s = (s + 1) & mask) {
    if (table_keys_[s] == key) return table_slots_[s];
    if (table_keys_[s] == kEmptyKey) return -1;
  }
}

std::int32_t FrameTsdf::FindOrInsert(std::uint64_t key) {
  const std::size_t mask = table_keys_.size() - 1;
  for (std::size_t s = HashSlot(key, table_bits_);; s = (s + 1) & mask) {
    if (table_keys_[s] == key) return table_slots_[s];
    if (table_keys_[s] == kEmptyKey) {
      table_keys_[s] = key;
      table_slots_[s] = static_cast<std::int32_t>(num_blocks_);
      if (num_blocks_ == blocks_.size()) {
        blocks_.resize(std::max<std::size_t>(256, blocks_.size() * 3 / 2));
        cameras_.resize(blocks_.size());
      }
      blocks_[num_blocks_].index = internal::IndexFromKey(key);
      cameras_[num_blocks_] = 0;
      return static_cast<std::int32_t>(num_blocks_++);
    }
  }
}

void FrameTsdf::Reset(std::size_t max_blocks) {
  num_blocks_ = 0;
  int bits = 4;
  while ((std::size_t{1} << bits) < 2 * max_blocks) ++bits;
  table_bits_ = bits;
  table_keys_.assign(std::size_t{1} << bits, kEmptyKey);
  table_slots_.resize(std::size_t{1} << bits);
  if (blocks_.size() < max_blocks) {  // FindOrInsert must not move blocks handed out
    blocks_.resize(max_blocks);
    cameras_.resize(max_blocks);
  }
}

FrameTsdfBlock& FrameTsdf::AddBlock(BlockIndex index) {
  return blocks_[static_cast<std::size_t>(FindOrInsert(BlockKey(index)))];
}

std::size_t FrameTsdf::MemoryBytes() const {
  std::size_t bytes = blocks_.capacity() * sizeof(FrameTsdfBlock) +
                      cameras_.capacity() * sizeof(std::uint64_t) +
                      table_keys_.capacity() * sizeof(std::uint64_t) +
                      table_slots_.capacity() * sizeof(std::int32_t);
  for (const auto& d : depth_m_) bytes += d.capacity() * sizeof(float);
  return bytes;
}

Status FrameTsdf::Fuse(std::span<const DepthFrameInput> frames, const Parallel& pool) {
  num_blocks_ = 0;
  table_bits_ = 0;  // Find answers -1 until the new index is built
  if (frames.size() > kMaxCameras) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("FrameTsdf::Fuse: {} frames, at most {} per frame set",
                                 frames.size(), kMaxCameras));
  }
  for (std::size_t c = 0; c < frames.size(); ++c) {
    if (frames[c].depth == nullptr || frames[c].depth->raw.empty()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("FrameTsdf::Fuse: frame {} has no depth image", c));
    }
    const DepthImage& d = *frames[c].depth;
    const MaskImage* m = frames[c].mask;
    if (m != nullptr && !m->empty() && (m->width() != d.width() || m->height() != d.height())) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("FrameTsdf::Fuse: frame {} mask is {}x{} but its depth {}x{}", c,
                                   m->width(), m->height(), d.width(), d.height()));
    }
    if (static_cast<std::int64_t>(d.width()) * d.height() >= kMaxPixels) {
      return MakeError(ErrorCode::kOutOfRange,
                       fmt::format("FrameTsdf::Fuse: frame {} depth is {}x{}, over {} pixels", c,
                                   d.width(), d.height(), kMaxPixels));
    }
  }
  const float min_z = config_.min_depth_m, max_z = config_.max_depth_m;

  const bool avx2 = kernel() == FrameTsdfKernel::kAvx2;

  // 1. Per camera, one pass over its rows: the depth in metres with the mask folded in (so the
  // voxel loop reads one value per pixel), and the blocks along the band of every pixel it keeps,
  // marched as TsdfVolume::Integrate allocates them.
  depth_m_.resize(frames.size());
  std::array<std::size_t, kMaxCameras> key_counts{};
  keys_.clear();
  const int stride = std::max(1, config_.allocation_stride);
  const int chunks = std::max(1, pool.threads() * 4);
  chunk_keys_.resize(static_cast<std::size_t>(chunks));
  for (std::size_t c = 0; c < frames.size(); ++c) {
    const DepthFrameInput& f = frames[c];
    const DepthImage& depth = *f.depth;
    const int width = depth.width(), height = depth.height();
    const MaskImage* mask = f.mask && !f.mask->empty() ? f.mask : nullptr;
    const float to_m = 1.0f / depth.units_per_m;
    const float rejected = f.carve_masked ? -1.0f : 0.0f;  // the sign of a masked-out pixel
    std::vector<float>& out = depth_m_[c];
    out.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
    const internal::BandMarcher marcher(f, config_);
    pool.For(0, chunks, 1, [&](std::int64_t cb, std::int64_t ce) {
      for (std::int64_t chunk = cb; chunk < ce; ++chunk) {
        std::vector<std::uint64_t>& keys = chunk_keys_[static_cast<std::size_t>(chunk)];
        keys.clear();
        internal::RecentKeys recent;
        const int v0 = static_cast<int>(chunk * height / chunks),
                  v1 = static_cast<int>((chunk + 1) * height / chunks);
        for (int v = v0; v < v1; ++v) {
          const std::uint16_t* row = depth.raw.Row(v).data();
          const std::uint8_t* m = mask ? mask->Row(v).data() : nullptr;
          float* o = out.data() + static_cast<std::size_t>(v) * static_cast<std::size_t>(width);
          const bool march_row = v % stride == 0;
          const Eigen::Vector3f row_dir = marcher.RowDir(v);
          // Pixels to march, four at a time.
          std::array<int, 4> pending_u;
          std::array<float, 4> pending_z;
          int pending = 0;
          const auto march = [&](int u) {
            if (u % stride != 0) return;
            pending_u[static_cast<std::size_t>(pending)] = u;
            pending_z[static_cast<std::size_t>(pending)] = o[u];
            if (++pending < 4) return;
            marcher.March4(pending_u.data(), pending_z.data(), 4, row_dir, recent, keys);
            pending = 0;
          };
          int u = 0;
#if TELEMESH_FRAME_TSDF_AVX2
          if (avx2) {
            std::array<std::uint16_t, 64> kept;
            while (u + 16 <= width) {
              const int groups = std::min(64, (width - u) / 16);
              ConvertRowAvx2(row + u, m != nullptr ? m + u : nullptr, o + u, groups, to_m, min_z,
                             max_z, rejected, kept.data());
              for (int g = 0; march_row && g < groups; ++g) {
                for (unsigned k = kept[static_cast<std::size_t>(g)]; k != 0; k &= k - 1)
                  march(u + 16 * g + std::countr_zero(k));
              }
              u += 16 * groups;
            }
          }
#endif
#if defined(__SSE2__)
          // Eight pixels at a time: depth to metres, the mask's sign, the depth range.
          const __m128 scale = _mm_set1_ps(to_m), lo_z = _mm_set1_ps(min_z),
                       hi_z = _mm_set1_ps(max_z), reject = _mm_set1_ps(rejected),
                       zero = _mm_setzero_ps();
          const __m128i zero_i = _mm_setzero_si128();
          for (; u + 8 <= width; u += 8) {
            const __m128i raw = _mm_loadu_si128(reinterpret_cast<const __m128i*>(row + u));
            __m128 d[2] = {_mm_mul_ps(_mm_cvtepi32_ps(_mm_unpacklo_epi16(raw, zero_i)), scale),
                           _mm_mul_ps(_mm_cvtepi32_ps(_mm_unpackhi_epi16(raw, zero_i)), scale)};
            __m128 drop[2] = {zero, zero};  // all ones where the mask rejects
            if (m != nullptr) {
              const __m128i m16 = _mm_unpacklo_epi8(
                  _mm_loadl_epi64(reinterpret_cast<const __m128i*>(m + u)), zero_i);
              drop[0] = _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_unpacklo_epi16(m16, zero_i), zero_i));
              drop[1] = _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_unpackhi_epi16(m16, zero_i), zero_i));
            }
            int kept = 0;
            for (std::size_t h = 0; h < 2; ++h) {
              const __m128 valid = _mm_and_ps(_mm_cmpge_ps(d[h], lo_z), _mm_cmple_ps(d[h], hi_z));
              const __m128 signed_d = _mm_or_ps(_mm_andnot_ps(drop[h], d[h]),
                                                _mm_and_ps(drop[h], _mm_mul_ps(d[h], reject)));
              const __m128 value = _mm_and_ps(valid, signed_d);
              _mm_storeu_ps(o + u + 4 * static_cast<int>(h), value);
              kept |= _mm_movemask_ps(_mm_cmpgt_ps(value, zero)) << (4 * h);
            }
            if (!march_row) continue;
            for (; kept != 0; kept &= kept - 1)
              march(u + std::countr_zero(static_cast<unsigned>(kept)));
          }
#endif
          for (; u < width; ++u) {
            const float d = static_cast<float>(row[u]) * to_m;
            const float sign = m == nullptr || m[u] != 0 ? 1.0f : rejected;
            o[u] = d >= min_z && d <= max_z ? d * sign : 0.0f;
            if (march_row && o[u] > 0) march(u);
          }
          if (pending > 0) {
            marcher.March4(pending_u.data(), pending_z.data(), pending, row_dir, recent, keys);
          }
        }
      }
    });
    internal::SortUnique(chunk_keys_, camera_keys_);
    keys_.insert(keys_.end(), camera_keys_.begin(), camera_keys_.end());
    key_counts[c] = camera_keys_.size();
  }
  const std::size_t key_bound = keys_.size();

  // 2. The union of the bands, with the cameras that touch each block.
  int bits = 4;
  while ((std::size_t{1} << bits) < 2 * key_bound) ++bits;
  table_bits_ = bits;
  table_keys_.assign(std::size_t{1} << bits, kEmptyKey);
  table_slots_.resize(std::size_t{1} << bits);
  {
    std::size_t k = 0;
    for (std::size_t c = 0; c < frames.size(); ++c) {
      for (std::size_t i = 0; i < key_counts[c]; ++i, ++k) {
        cameras_[static_cast<std::size_t>(FindOrInsert(keys_[k]))] |= std::uint64_t{1} << c;
      }
    }
  }

  // 3. Every block once, in the kernel chosen for this CPU.
  std::array<View, kMaxCameras> views{};
  for (std::size_t c = 0; c < frames.size(); ++c) {
    views[c] = {PinholeF::From(frames[c].intrinsics), frames[c].T_world_cam.Inverse().cast<float>(),
                depth_m_[c].data(), frames[c].depth->width(), frames[c].depth->height()};
  }
  const FuseJob job{views.data(), &config_, blocks_.data(), cameras_.data(),
                    config_.weighting == TsdfWeighting::kDepthNoise};
  pool.For(0, static_cast<std::int64_t>(num_blocks_), 4, [&](std::int64_t b, std::int64_t e) {
#if TELEMESH_FRAME_TSDF_AVX2
    if (avx2) {
      FuseBlocksAvx2(job, frames.size(), static_cast<std::size_t>(b), static_cast<std::size_t>(e));
      return;
    }
#endif
    FuseBlocksSse2(job, static_cast<std::size_t>(b), static_cast<std::size_t>(e));
  });
  return {};
}

}  // namespace telemesh::fusion
