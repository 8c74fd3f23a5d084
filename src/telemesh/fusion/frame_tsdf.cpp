#include "telemesh/fusion/frame_tsdf.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "telemesh/core/cpu_features.hpp"
#include "telemesh/fusion/band_blocks.hpp"
#include "telemesh/fusion/internal/tsdf_kernel.hpp"

#define TELEMESH_FRAME_TSDF_AVX2 TELEMESH_TSDF_AVX2

namespace telemesh::fusion {
namespace {

using internal::BlockCorner;
using internal::F4;
using internal::HashSlot;
using internal::I4;
using internal::kEmptyKey;
using internal::ProjectBlock;
using internal::Select;
using internal::Splat;
using internal::View;

// What the voxel loop reads: the cameras, the blocks and which cameras touch each.
struct FuseJob {
  const View* views;
  const TsdfConfig* config;
  FrameTsdfBlock* blocks;
  const std::uint64_t* cameras;
  bool noise_weight;
};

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
      ProjectBlock<false>(job.views[std::countr_zero(cams)], corner, voxel_m, *job.config,
                          [&](int v, I4 seen, F4 t, F4, I4) {
                            const F4 value = Select(seen, t, Splat(FrameTsdfBlock::kUnobserved));
                            std::memcpy(out + v, &value, sizeof(value));
                          });
      continue;
    }
    sum_wt.fill(0.0f);
    sum_w.fill(0.0f);
    for (; cams != 0; cams &= cams - 1) {
      const View& view = job.views[std::countr_zero(cams)];
      ProjectBlock<false>(view, corner, voxel_m, *job.config, [&](int v, I4 seen, F4 t, F4 d, I4) {
        // internal::DepthNoiseWeight, per lane.
        F4 w = job.noise_weight ? internal::NoiseWeight4(d) : Splat(1.0f);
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
using internal::Avx2Camera;
using internal::Avx2Row;

__attribute__((target("avx2"))) void FuseBlocksAvx2(const FuseJob& job, std::size_t num_views,
                                                    std::size_t b, std::size_t e) {
  const TsdfConfig& config = *job.config;
  const float voxel_m = config.voxel_m;
  std::array<Avx2Camera, FrameTsdf::kMaxCameras> cams;
  std::array<Eigen::Vector3f, FrameTsdf::kMaxCameras> step_y, step_z;
  for (std::size_t c = 0; c < num_views; ++c) {
    const View& v = job.views[c];
    step_y[c] = v.T_cam_world.R.col(1) * voxel_m;
    step_z[c] = v.T_cam_world.R.col(2) * voxel_m;
    cams[c] = internal::MakeAvx2Camera(v, voxel_m);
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
          internal::ProjectRowAvx2<false>(cams[block_cams[0]], r, config, p);
          _mm256_storeu_ps(row, _mm256_blendv_ps(unobserved, p.t, p.seen));
          continue;
        }
        __m256 swt = zero, sw = zero;
        for (std::size_t k = 0; k < n; ++k) {
          const Eigen::Vector3f r = at_y[k][static_cast<std::size_t>(y)] + at_z[k];
          internal::ProjectRowAvx2<false>(cams[block_cams[k]], r, config, p);
          // internal::DepthNoiseWeight, per lane.
          __m256 w = job.noise_weight ? internal::NoiseWeightAvx2(p.d) : _mm256_set1_ps(1.0f);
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

  const bool avx2 = kernel() == FrameTsdfKernel::kAvx2;

  // 1. Per camera, one pass over its rows: the depth in metres with the mask folded in (so the
  // voxel loop reads one value per pixel), and the blocks along the band of every pixel it keeps,
  // marched as TsdfVolume::Integrate allocates them.
  depth_m_.resize(frames.size());
  std::array<std::size_t, kMaxCameras> key_counts{};
  keys_.clear();
  TsdfConfig band = config_;
  band.truncation_sigmas = 0;  // the kernel does not adapt the truncation
  for (std::size_t c = 0; c < frames.size(); ++c) {
    internal::PrepareDepth(frames[c], band, pool, avx2, chunk_keys_, depth_m_[c], camera_keys_);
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
