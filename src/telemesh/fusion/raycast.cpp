#include "telemesh/fusion/raycast.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "telemesh/fusion/band_blocks.hpp"

namespace telemesh::fusion {
namespace {

// Voxel and trilinear reads of the map, remembering the last block found (a ray stays in one
// block for several samples).
class Sampler {
 public:
  Sampler(const TsdfVolume& volume, float min_weight)
      : volume_(volume), inv_voxel_(1.0f / volume.config().voxel_m), min_w_(min_weight) {}

  float inv_voxel() const { return inv_voxel_; }

  // The block holding global voxel (i, j, k), or -1.
  std::int64_t BlockOf(int i, int j, int k) {
    const BlockIndex b{i >> 3, j >> 3, k >> 3};  // arithmetic shift: floor division by 8
    if (!(b == last_)) {
      last_ = b;
      last_id_ = volume_.FindId(b);
    }
    return last_id_;
  }

  // The trilinear tsdf at world point p; false where a corner is missing or unobserved.
  bool Trilinear(const Eigen::Vector3f& p, float& value) {
    const Eigen::Vector3f g = p * inv_voxel_;
    const int i = internal::FloorInt(g.x()), j = internal::FloorInt(g.y()),
              k = internal::FloorInt(g.z());
    const float fx = g.x() - static_cast<float>(i), fy = g.y() - static_cast<float>(j),
                fz = g.z() - static_cast<float>(k);
    std::array<float, 8> c;
    if ((i & 7) != 7 && (j & 7) != 7 && (k & 7) != 7) {
      // All eight corners in one block.
      const std::int64_t id = BlockOf(i, j, k);
      if (id < 0) return false;
      const TsdfBlock& b = volume_.block(static_cast<std::size_t>(id));
      const int base = ((k & 7) * kBlockSide + (j & 7)) * kBlockSide + (i & 7);
      for (int n = 0; n < 8; ++n) {
        const auto at = static_cast<std::size_t>(base + (n & 1) + ((n >> 1) & 1) * kBlockSide +
                                                 ((n >> 2) & 1) * kBlockSide * kBlockSide);
        if (!(b.weight[at] > min_w_)) return false;
        c[static_cast<std::size_t>(n)] = b.tsdf[at];
      }
    } else {
      for (int n = 0; n < 8; ++n) {
        if (!Voxel(i + (n & 1), j + ((n >> 1) & 1), k + ((n >> 2) & 1),
                   c[static_cast<std::size_t>(n)]))
          return false;
      }
    }
    const float x00 = c[0] + fx * (c[1] - c[0]), x10 = c[2] + fx * (c[3] - c[2]);
    const float x01 = c[4] + fx * (c[5] - c[4]), x11 = c[6] + fx * (c[7] - c[6]);
    const float y0 = x00 + fy * (x10 - x00), y1 = x01 + fy * (x11 - x01);
    value = y0 + fz * (y1 - y0);
    return true;
  }

  bool Voxel(int i, int j, int k, float& value) {
    const std::int64_t id = BlockOf(i, j, k);
    if (id < 0) return false;
    const TsdfBlock& b = volume_.block(static_cast<std::size_t>(id));
    const auto at =
        static_cast<std::size_t>(((k & 7) * kBlockSide + (j & 7)) * kBlockSide + (i & 7));
    if (!(b.weight[at] > min_w_)) return false;
    value = b.tsdf[at];
    return true;
  }

  // The colour of the voxel nearest p, or black.
  Rgb8 Color(const Eigen::Vector3f& p) {
    const Eigen::Vector3f g = p * inv_voxel_;
    const int i = internal::FloorInt(g.x() + 0.5f), j = internal::FloorInt(g.y() + 0.5f),
              k = internal::FloorInt(g.z() + 0.5f);
    const std::int64_t id = BlockOf(i, j, k);
    if (id < 0) return {};
    const TsdfColorBlock* c = volume_.color(static_cast<std::size_t>(id));
    if (c == nullptr) return {};
    return (*c)[static_cast<std::size_t>(((k & 7) * kBlockSide + (j & 7)) * kBlockSide + (i & 7))];
  }

 private:
  const TsdfVolume& volume_;
  float inv_voxel_, min_w_;
  BlockIndex last_{std::numeric_limits<std::int32_t>::min(), 0, 0};
  std::int64_t last_id_ = -1;
};

}  // namespace

void Raycast(const TsdfVolume& volume, const PinholeIntrinsics& intrinsics,
             const Transform3d& T_world_cam, const Parallel& pool, RaycastImages& out,
             const RaycastConfig& config) {
  const int width = intrinsics.width, height = intrinsics.height;
  out.points.Resize(width, height);
  out.normals.Resize(width, height);
  if (volume.has_color()) {
    out.color.Resize(width, height);
  } else {
    out.color = {};
  }
  const PinholeF K = PinholeF::From(intrinsics);
  const Transform3f T = T_world_cam.cast<float>();
  const float voxel = volume.config().voxel_m;
  const float trunc = volume.config().truncation_m;
  const float block_m = voxel * static_cast<float>(kBlockSide);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const Eigen::Vector3f none(nan, nan, nan);
  const bool colors = volume.has_color();
  pool.For(0, height, 4, [&](std::int64_t rb, std::int64_t re) {
    Sampler sampler(volume, config.min_weight);
    for (auto v = static_cast<int>(rb); v < static_cast<int>(re); ++v) {
      for (int u = 0; u < width; ++u) {
        out.points(u, v) = none;
        out.normals(u, v) = none;
        if (colors) out.color(u, v) = {};
        // p(z) = o + z d, z the depth along the optical axis.
        const Eigen::Vector3f d_cam((static_cast<float>(u) - K.cx) / K.fx,
                                    (static_cast<float>(v) - K.cy) / K.fy, 1.0f);
        const Eigen::Vector3f d = T.R * d_cam, o = T.t;
        const float metres_per_z = d.norm();
        float z = config.min_depth_m, prev_z = 0, prev_f = 0;
        bool prev = false, hit = false;
        while (z < config.max_depth_m) {
          const Eigen::Vector3f p = o + z * d;
          const Eigen::Vector3f g = p * sampler.inv_voxel();
          const int i = internal::FloorInt(g.x()), j = internal::FloorInt(g.y()),
                    k = internal::FloorInt(g.z());
          if (sampler.BlockOf(i, j, k) < 0) {
            // No block: no sample in it has its lower corner; skip to where the ray leaves it.
            float t_exit = std::numeric_limits<float>::max();
            const std::array<int, 3> b = {i >> 3, j >> 3, k >> 3};
            for (int a = 0; a < 3; ++a) {
              const float da = d[a];
              if (da == 0) continue;
              const float face = (static_cast<float>(da > 0 ? b[static_cast<std::size_t>(a)] + 1
                                                            : b[static_cast<std::size_t>(a)])) *
                                 block_m;
              t_exit = std::min(t_exit, (face - p[a]) / da);
            }
            z += std::max(t_exit, 0.0f) + 1e-3f * voxel / metres_per_z;
            prev = false;
            continue;
          }
          float f = 0;
          if (!sampler.Trilinear(p, f)) {
            z += voxel / metres_per_z;
            prev = false;
            continue;
          }
          if (f < 0) {
            if (prev && prev_f > 0) {
              // The zero crossing between the two samples, linearly, then once more from the
              // sample there (regula falsi).
              float z_hit = prev_z + (z - prev_z) * prev_f / (prev_f - f);
              float f_hit = 0;
              if (sampler.Trilinear(o + z_hit * d, f_hit) && f_hit != 0) {
                if (f_hit > 0) {
                  z_hit = z_hit + (z - z_hit) * f_hit / (f_hit - f);
                } else {
                  z_hit = prev_z + (z_hit - prev_z) * prev_f / (prev_f - f_hit);
                }
              }
              z = z_hit;
              hit = true;
            }
            break;  // behind a surface (or entered it from unobserved space): no hit
          }
          prev = true;
          prev_z = z;
          prev_f = f;
          // The tsdf is a distance in truncation units, measured along the camera axis, which is
          // at least the distance to the surface: step most of it, and at least a voxel.
          z += std::max(voxel, 0.8f * f * trunc) / metres_per_z;
        }
        if (!hit) continue;
        const Eigen::Vector3f p = o + z * d;
        out.points(u, v) = z * d_cam;
        // The tsdf gradient by central differences a voxel apart; it points to free space.
        Eigen::Vector3f grad;
        bool ok = true;
        for (int a = 0; a < 3 && ok; ++a) {
          Eigen::Vector3f e = Eigen::Vector3f::Zero();
          e[a] = voxel;
          float fp = 0, fm = 0;
          ok = sampler.Trilinear(p + e, fp) && sampler.Trilinear(p - e, fm);
          grad[a] = fp - fm;
        }
        if (ok && grad.squaredNorm() > 0) out.normals(u, v) = T.R.transpose() * grad.normalized();
        if (colors) out.color(u, v) = sampler.Color(p);
      }
    }
  });
}

}  // namespace telemesh::fusion
