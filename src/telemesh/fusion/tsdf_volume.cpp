#include "telemesh/fusion/tsdf_volume.hpp"

#include "telemesh/fusion/band_blocks.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace telemesh::fusion {
namespace internal {

BlockIndex IndexFromKey(std::uint64_t key) {
  const auto part = [&](int shift) {
    return static_cast<std::int32_t>(static_cast<std::int64_t>((key >> shift) & 0x1FFFFF) -
                                     kKeyOffset);
  };
  return {part(42), part(21), part(0)};
}

void SortUnique(const std::vector<std::vector<std::uint64_t>>& chunk_keys,
                std::vector<std::uint64_t>& keys) {
  keys.clear();
  for (const auto& k : chunk_keys) keys.insert(keys.end(), k.begin(), k.end());
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
}

void BandBlockKeys(const DepthFrameInput& frame, const TsdfConfig& config, const Parallel& pool,
                   std::vector<std::vector<std::uint64_t>>& chunk_keys,
                   std::vector<std::uint64_t>& keys_out) {
  const DepthImage& depth = *frame.depth;
  const int width = depth.width(), height = depth.height();
  const float to_m = 1.0f / depth.units_per_m;
  const float min_z = config.min_depth_m, max_z = config.max_depth_m;
  const MaskImage* mask = frame.mask && !frame.mask->empty() ? frame.mask : nullptr;
  const int stride = std::max(1, config.allocation_stride);
  const BandMarcher marcher(frame, config);
  const int chunks = std::max(1, pool.threads() * 4);
  chunk_keys.resize(static_cast<std::size_t>(chunks));
  pool.For(0, chunks, 1, [&](std::int64_t cb, std::int64_t ce) {
    for (std::int64_t c = cb; c < ce; ++c) {
      std::vector<std::uint64_t>& keys = chunk_keys[static_cast<std::size_t>(c)];
      keys.clear();
      RecentKeys recent;
      const int v0 = static_cast<int>(c * height / chunks),
                v1 = static_cast<int>((c + 1) * height / chunks);
      for (int v = v0 - v0 % stride + (v0 % stride ? stride : 0); v < v1; v += stride) {
        const std::uint16_t* row = depth.raw.Row(v).data();
        const std::uint8_t* row_mask = mask ? mask->Row(v).data() : nullptr;
        const Eigen::Vector3f row_dir = marcher.RowDir(v);
        for (int u = 0; u < width; u += stride) {
          const float z = static_cast<float>(row[u]) * to_m;
          if (z < min_z || z > max_z || (row_mask && row_mask[u] == 0)) continue;
          marcher.March(u, row_dir, z, recent, keys);
        }
      }
    }
  });
  SortUnique(chunk_keys, keys_out);
}

}  // namespace internal

std::uint64_t BlockKey(BlockIndex b) { return internal::PackKey(b.x, b.y, b.z); }

TsdfVolume::TsdfVolume(const TsdfConfig& config) : config_(config) {}

const TsdfBlock* TsdfVolume::Find(BlockIndex index) const {
  const auto it = index_.find(BlockKey(index));
  return it == index_.end() ? nullptr : &block(it->second);
}

std::uint32_t TsdfVolume::FindOrAllocate(BlockIndex index, bool reset) {
  const auto [it, inserted] =
      index_.try_emplace(BlockKey(index), static_cast<std::uint32_t>(num_blocks_));
  if (inserted) {
    if (num_blocks_ == slabs_.size() * kSlabBlocks) {
      slabs_.push_back(std::make_unique<TsdfBlock[]>(kSlabBlocks));
    } else if (num_blocks_ < slabs_.size() * kSlabBlocks && reused_ && reset) {
      Block(num_blocks_).voxels.fill(TsdfVoxel{});  // a block from before Clear(): already paged in
    }
    Block(num_blocks_++).index = index;
  }
  return it->second;
}

void TsdfVolume::Clear() {
  num_blocks_ = 0;
  index_.clear();
  reused_ = true;
}

std::size_t TsdfVolume::MemoryBytes() const {
  return slabs_.size() * kSlabBlocks * sizeof(TsdfBlock) +
         index_.size() * (sizeof(std::uint64_t) + sizeof(std::uint32_t) + 2 * sizeof(void*));
}

std::vector<BlockIndex> TsdfVolume::Integrate(const DepthFrameInput& frame, const Parallel& pool) {
  const DepthImage& depth = *frame.depth;
  const int width = depth.width(), height = depth.height();
  const PinholeF K = PinholeF::From(frame.intrinsics);
  const Transform3f T_cam_world = frame.T_world_cam.Inverse().cast<float>();
  const float to_m = 1.0f / depth.units_per_m;
  const float trunc = config_.truncation_m;
  const float min_z = config_.min_depth_m, max_z = config_.max_depth_m;
  const MaskImage* mask = frame.mask && !frame.mask->empty() ? frame.mask : nullptr;

  // 1. Blocks the frame touches.
  internal::BandBlockKeys(frame, config_, pool, scratch_keys_, merged_keys_);

  std::vector<std::uint32_t> ids(merged_keys_.size());
  std::vector<BlockIndex> touched(merged_keys_.size());
  for (std::size_t i = 0; i < merged_keys_.size(); ++i) {
    touched[i] = internal::IndexFromKey(merged_keys_[i]);
    ids[i] = FindOrAllocate(touched[i]);
  }

  // 2. Projective update of every voxel of those blocks (sdf measured along the optical axis, as
  // Open3D does).
  const bool noise_weight = config_.weighting == TsdfWeighting::kDepthNoise;
  const ColorImage* color =
      frame.color && frame.color->width() == width && frame.color->height() == height ? frame.color
                                                                                      : nullptr;
  const float max_w = config_.max_weight;
  const bool carve = frame.carve_masked;
  const Eigen::Vector3f step_x = T_cam_world.R.col(0) * config_.voxel_m;
  const Eigen::Vector3f step_y = T_cam_world.R.col(1) * config_.voxel_m;
  const Eigen::Vector3f step_z = T_cam_world.R.col(2) * config_.voxel_m;
  pool.For(0, static_cast<std::int64_t>(ids.size()), 4, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      TsdfBlock& block = Block(ids[static_cast<std::size_t>(i)]);
      const Eigen::Vector3f origin =
          T_cam_world * VoxelCenter(block.index.x * kBlockSide, block.index.y * kBlockSide,
                                    block.index.z * kBlockSide);
      TsdfVoxel* voxel = block.voxels.data();
      for (int z = 0; z < kBlockSide; ++z) {
        for (int y = 0; y < kBlockSide; ++y) {
          Eigen::Vector3f p =
              origin + static_cast<float>(y) * step_y + static_cast<float>(z) * step_z;
          for (int x = 0; x < kBlockSide; ++x, p += step_x, ++voxel) {
            if (p.z() <= min_z) continue;
            const float inv_z = 1.0f / p.z();
            const float fu = K.fx * p.x() * inv_z + K.cx, fv = K.fy * p.y() * inv_z + K.cy;
            if (fu < -0.5f || fv < -0.5f) continue;
            const int u = static_cast<int>(fu + 0.5f), v = static_cast<int>(fv + 0.5f);
            if (u >= width || v >= height) continue;
            const float d = static_cast<float>(depth.raw(u, v)) * to_m;
            if (d < min_z || d > max_z) continue;
            const float sdf = d - p.z();
            if (mask && (*mask)(u, v) == 0 && (!carve || sdf < trunc)) continue;
            if (sdf < -trunc) continue;
            const float tsdf = std::min(1.0f, sdf / trunc);
            const float w = noise_weight ? internal::DepthNoiseWeight(d) : 1.0f;
            const float w_old = voxel->weight, w_sum = w_old + w;
            voxel->tsdf = (voxel->tsdf * w_old + tsdf * w) / w_sum;
            if (color) {
              const Rgb8 c = (*color)(u, v);
              const float a = w / w_sum;
              auto mix = [a](std::uint8_t old, std::uint8_t now) {
                return static_cast<std::uint8_t>(
                    static_cast<float>(old) +
                    a * (static_cast<float>(now) - static_cast<float>(old)) + 0.5f);
              };
              voxel->color = {mix(voxel->color.r, c.r), mix(voxel->color.g, c.g),
                              mix(voxel->color.b, c.b)};
            }
            voxel->weight = std::min(w_sum, max_w);
          }
        }
      }
    }
  });
  return touched;
}

}  // namespace telemesh::fusion
