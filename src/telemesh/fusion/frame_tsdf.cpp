#include "telemesh/fusion/frame_tsdf.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

#include <fmt/format.h>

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

// Projects the voxels of the block with lowest voxel centre `corner` (world) into `view` and calls
// update(voxel, d, t) for each voxel the camera observes: t the truncated sdf in [-1, 1], d the
// pixel's depth. Projective sdf along the optical axis, as TsdfVolume::Integrate (and Open3D).
template <typename Update>
void ProjectBlock(const View& view, const Eigen::Vector3f& corner, float voxel_m,
                  const TsdfConfig& config, Update&& update) {
  const Eigen::Vector3f origin = view.T_cam_world * corner;
  const Eigen::Vector3f sx = view.T_cam_world.R.col(0) * voxel_m;
  const Eigen::Vector3f sy = view.T_cam_world.R.col(1) * voxel_m;
  const Eigen::Vector3f sz = view.T_cam_world.R.col(2) * voxel_m;
  const float trunc = config.truncation_m, inv_trunc = 1.0f / config.truncation_m;
  const float min_z = config.min_depth_m;
  const float fx = view.K.fx, fy = view.K.fy;
  // +0.5: a pixel's centre is at its integer coordinate, so floor(f + 0.5) is the nearest pixel.
  const float cx = view.K.cx + 0.5f, cy = view.K.cy + 0.5f;
  const auto w = static_cast<float>(view.width), h = static_cast<float>(view.height);
  int voxel = 0;
  for (int z = 0; z < kBlockSide; ++z) {
    for (int y = 0; y < kBlockSide; ++y) {
      const Eigen::Vector3f row = origin + static_cast<float>(y) * sy + static_cast<float>(z) * sz;
      for (int x = 0; x < kBlockSide; ++x, ++voxel) {
        const float fxs = static_cast<float>(x);
        const float pz = row.z() + fxs * sx.z();
        if (pz <= min_z) continue;
        const float px = row.x() + fxs * sx.x(), py = row.y() + fxs * sx.y();
        const float inv_z = 1.0f / pz;
        const float fu = fx * px * inv_z + cx, fv = fy * py * inv_z + cy;
        if (!(fu >= 0 && fv >= 0 && fu < w && fv < h)) continue;
        const float d = view.depth_m[static_cast<int>(fv) * view.width + static_cast<int>(fu)];
        if (d == 0) continue;
        const float ad = std::abs(d), sdf = ad - pz;
        if (sdf < -trunc || (d < 0 && sdf < trunc)) continue;
        update(voxel, ad, std::min(1.0f, sdf * inv_trunc));
      }
    }
  }
}

}  // namespace

FrameTsdf::FrameTsdf(const TsdfConfig& config) : config_(config) {}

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
  }
  const float min_z = config_.min_depth_m, max_z = config_.max_depth_m;
  const float voxel_m = config_.voxel_m;

  // 1. Per camera: the blocks of its band (as Integrate allocates them), and its depth in metres
  // with the mask folded in, so the voxel loop reads one value per pixel.
  depth_m_.resize(frames.size());
  std::size_t key_bound = 0;
  std::array<std::size_t, kMaxCameras> key_counts{};
  keys_.clear();
  std::vector<std::uint64_t>& camera_keys = camera_keys_;
  for (std::size_t c = 0; c < frames.size(); ++c) {
    internal::BandBlockKeys(frames[c], config_, pool, chunk_keys_, camera_keys);
    keys_.insert(keys_.end(), camera_keys.begin(), camera_keys.end());
    key_counts[c] = camera_keys.size();
    key_bound += camera_keys.size();

    const DepthFrameInput& f = frames[c];
    const DepthImage& depth = *f.depth;
    const int width = depth.width(), height = depth.height();
    const MaskImage* mask = f.mask && !f.mask->empty() ? f.mask : nullptr;
    const float to_m = 1.0f / depth.units_per_m;
    std::vector<float>& out = depth_m_[c];
    out.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
    const bool carve = f.carve_masked;
    pool.For(0, height, 16, [&](std::int64_t vb, std::int64_t ve) {
      for (auto v = static_cast<int>(vb); v < static_cast<int>(ve); ++v) {
        const std::uint16_t* row = depth.raw.Row(v).data();
        const std::uint8_t* m = mask ? mask->Row(v).data() : nullptr;
        float* o = out.data() + static_cast<std::size_t>(v) * static_cast<std::size_t>(width);
        for (int u = 0; u < width; ++u) {
          const float d = static_cast<float>(row[u]) * to_m;
          const bool valid = d >= min_z && d <= max_z;
          const bool keep = m == nullptr || m[u] != 0;
          o[u] = !valid ? 0.0f : keep ? d : carve ? -d : 0.0f;
        }
      }
    });
  }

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

  // 3. Every block once: each camera whose band touches it projects its voxels, and the weighted
  // average of their truncated sdfs is the voxel's value (Curless & Levoy 1996, eq. 1-2).
  std::array<View, kMaxCameras> views{};
  for (std::size_t c = 0; c < frames.size(); ++c) {
    views[c] = {PinholeF::From(frames[c].intrinsics), frames[c].T_world_cam.Inverse().cast<float>(),
                depth_m_[c].data(), frames[c].depth->width(), frames[c].depth->height()};
  }
  const bool noise_weight = config_.weighting == TsdfWeighting::kDepthNoise;
  pool.For(0, static_cast<std::int64_t>(num_blocks_), 4, [&](std::int64_t b, std::int64_t e) {
    std::array<float, kBlockVoxels> sum_wt, sum_w;
    for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
      FrameTsdfBlock& block = blocks_[i];
      const Eigen::Vector3f corner(static_cast<float>(block.index.x * kBlockSide) * voxel_m,
                                   static_cast<float>(block.index.y * kBlockSide) * voxel_m,
                                   static_cast<float>(block.index.z * kBlockSide) * voxel_m);
      std::uint64_t cams = cameras_[i];
      block.tsdf.fill(FrameTsdfBlock::kUnobserved);
      if (std::popcount(cams) == 1) {
        // One camera: its value is the average, whatever its weight.
        ProjectBlock(views[static_cast<std::size_t>(std::countr_zero(cams))], corner, voxel_m,
                     config_,
                     [&](int v, float, float t) { block.tsdf[static_cast<std::size_t>(v)] = t; });
        continue;
      }
      sum_wt.fill(0.0f);
      sum_w.fill(0.0f);
      for (; cams != 0; cams &= cams - 1) {
        const View& view = views[static_cast<std::size_t>(std::countr_zero(cams))];
        ProjectBlock(view, corner, voxel_m, config_, [&](int v, float d, float t) {
          const float w = noise_weight ? internal::DepthNoiseWeight(d) : 1.0f;
          sum_wt[static_cast<std::size_t>(v)] += w * t;
          sum_w[static_cast<std::size_t>(v)] += w;
        });
      }
      for (std::size_t v = 0; v < kBlockVoxels; ++v) {
        if (sum_w[v] > 0) block.tsdf[v] = sum_wt[v] / sum_w[v];
      }
    }
  });
  return {};
}

}  // namespace telemesh::fusion
