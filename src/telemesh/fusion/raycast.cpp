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

constexpr int kTile = 8;  // pixels per range-image tile side

// Fills out.tiles with the depth range (along the optical axis) that the volume's blocks cover in
// each tile: blocks are boxes one voxel larger than the voxels they hold (the trilinear reads reach
// that far), projected by their corners. A box reaching the near plane covers every tile.
void BuildRangeImage(const TsdfVolume& volume, const PinholeF& K, int width, int height,
                     const Transform3f& T_cam_world, const RaycastConfig& config,
                     const Parallel& pool, RaycastImages& out) {
  const int tw = (width + kTile - 1) / kTile, th = (height + kTile - 1) / kTile;
  const float inf = std::numeric_limits<float>::infinity();
  out.tiles.assign(static_cast<std::size_t>(tw) * static_cast<std::size_t>(th), {inf, -inf});
  const std::size_t n = volume.num_blocks();
  out.rects.resize(n);
  const float voxel = volume.config().voxel_m;
  const float near_z = std::max(0.02f, 0.5f * config.min_depth_m);
  pool.For(0, static_cast<std::int64_t>(n), 256, [&](std::int64_t b0, std::int64_t b1) {
    for (auto i = static_cast<std::size_t>(b0); i < static_cast<std::size_t>(b1); ++i) {
      const BlockIndex b = volume.block(i).index;
      const Eigen::Vector3f lo = Eigen::Vector3f(static_cast<float>(b.x), static_cast<float>(b.y),
                                                 static_cast<float>(b.z)) *
                                     (voxel * static_cast<float>(kBlockSide)) -
                                 Eigen::Vector3f::Constant(voxel);
      const float side = voxel * static_cast<float>(kBlockSide + 1);
      float z_min = inf, z_max = -inf, u_min = inf, u_max = -inf, v_min = inf, v_max = -inf;
      bool near = false;
      for (int c = 0; c < 8; ++c) {
        const Eigen::Vector3f corner =
            lo + Eigen::Vector3f((c & 1) ? side : 0, (c & 2) ? side : 0, (c & 4) ? side : 0);
        const Eigen::Vector3f q = T_cam_world * corner;
        z_min = std::min(z_min, q.z());
        z_max = std::max(z_max, q.z());
        if (q.z() < near_z) {
          near = true;
          continue;
        }
        const Eigen::Vector2f px = K.Project(q);
        u_min = std::min(u_min, px.x());
        u_max = std::max(u_max, px.x());
        v_min = std::min(v_min, px.y());
        v_max = std::max(v_max, px.y());
      }
      RaycastImages::BlockRect& r = out.rects[i];
      r.z_min = std::max(z_min, 0.0f);
      r.z_max = z_max;
      if (z_max < config.min_depth_m || z_min > config.max_depth_m) {
        r.u0 = 1;
        r.u1 = 0;
        continue;
      }
      if (near) {  // the box reaches behind the near plane: any ray may cross it
        u_min = v_min = -inf;
        u_max = v_max = inf;
      }
      const auto tile = [](float px, int limit) {
        return static_cast<std::int16_t>(std::clamp(
            std::floor((px + 0.5f) / static_cast<float>(kTile)), -1.0f, static_cast<float>(limit)));
      };
      r.u0 = std::max<std::int16_t>(0, tile(u_min, tw));
      r.u1 = std::min<std::int16_t>(static_cast<std::int16_t>(tw - 1), tile(u_max, tw));
      r.v0 = std::max<std::int16_t>(0, tile(v_min, th));
      r.v1 = std::min<std::int16_t>(static_cast<std::int16_t>(th - 1), tile(v_max, th));
    }
  });
  // Tile rows in parallel: each task owns its rows and reads every rectangle.
  pool.For(0, th, 2, [&](std::int64_t r0, std::int64_t r1) {
    for (const RaycastImages::BlockRect& r : out.rects) {
      if (r.u0 > r.u1) continue;
      const int v0 = std::max<int>(r.v0, static_cast<int>(r0));
      const int v1 = std::min<int>(r.v1, static_cast<int>(r1) - 1);
      for (int tv = v0; tv <= v1; ++tv) {
        RaycastImages::TileRange* row = &out.tiles[static_cast<std::size_t>(tv) * tw];
        for (int tu = r.u0; tu <= r.u1; ++tu) {
          row[tu].z_min = std::min(row[tu].z_min, r.z_min);
          row[tu].z_max = std::max(row[tu].z_max, r.z_max);
        }
      }
    }
  });
}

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
  BuildRangeImage(volume, K, width, height, T.Inverse(), config, pool, out);
  const int tiles_w = (width + kTile - 1) / kTile;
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
        const RaycastImages::TileRange& range =
            out.tiles[static_cast<std::size_t>(v / kTile) * tiles_w +
                      static_cast<std::size_t>(u / kTile)];
        // The tile's range is along the axis, as z is.
        float z = std::max(config.min_depth_m, range.z_min), prev_z = 0, prev_f = 0;
        const float z_end = std::min(config.max_depth_m, range.z_max);
        bool prev = false, hit = false;
        while (z < z_end) {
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
            // Unobserved space in a block: the band in front of every surface is observed at least
            // a truncation deep, so half of one is safe to step.
            z += std::max(voxel, 0.5f * trunc) / metres_per_z;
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
        if (colors) out.color(u, v) = sampler.Color(p);
      }
    }
  });
  // Normals from the hits of the neighbouring rays (KinectFusion's vertex-map normals): the cross
  // product of central differences, one-sided at a depth jump or a missing neighbour; none where
  // neither side of an axis lies on the same surface. Six trilinear reads per pixel cost more.
  const float jump = 4.0f * voxel;
  pool.For(0, height, 8, [&](std::int64_t rb, std::int64_t re) {
    for (auto v = static_cast<int>(rb); v < static_cast<int>(re); ++v) {
      for (int u = 0; u < width; ++u) {
        const Eigen::Vector3f& p = out.points(u, v);
        if (!std::isfinite(p.z())) continue;
        const auto near = [&](int x, int y, Eigen::Vector3f& q) {
          if (x < 0 || y < 0 || x >= width || y >= height) return false;
          q = out.points(x, y);
          return std::isfinite(q.z()) && std::abs(q.z() - p.z()) < jump;
        };
        Eigen::Vector3f l, r, t, b;
        const bool hl = near(u - 1, v, l), hr = near(u + 1, v, r);
        const bool ht = near(u, v - 1, t), hb = near(u, v + 1, b);
        if ((!hl && !hr) || (!ht && !hb)) continue;
        const Eigen::Vector3f dx = (hr ? r : p) - (hl ? l : p);
        const Eigen::Vector3f dy = (hb ? b : p) - (ht ? t : p);
        Eigen::Vector3f n = dx.cross(dy);
        const float len = n.norm();
        if (!(len > 0)) continue;
        n /= len;
        if (n.dot(p) > 0) n = -n;  // towards the camera
        out.normals(u, v) = n;
      }
    }
  });
}

}  // namespace telemesh::fusion
