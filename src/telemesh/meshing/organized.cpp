#include "telemesh/meshing/organized.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace telemesh::meshing {

void AppendDepthGridMesh(const DepthImage& depth, const PinholeIntrinsics& k,
                         const Transform3d& T_world_cam, const MaskImage* mask,
                         const OrganizedConfig& config, std::uint8_t source_camera,
                         TriangleMesh& mesh, OrganizedScratch& scratch) {
  const int step = std::max(1, config.pixel_step);
  const int gw = (depth.width() + step - 1) / step, gh = (depth.height() + step - 1) / step;
  scratch.vertex_of_pixel.assign(static_cast<std::size_t>(gw) * static_cast<std::size_t>(gh), -1);
  const Eigen::Matrix3f R = T_world_cam.R.cast<float>();
  const Eigen::Vector3f t = T_world_cam.t.cast<float>();
  const float to_m = 1.0f / depth.units_per_m;
  const bool tag = source_camera != kNoCamera;
  if (tag && mesh.source_camera.size() != mesh.positions.size()) {
    mesh.source_camera.resize(mesh.positions.size(), kNoCamera);
  }
  const auto fx = static_cast<float>(k.fx), fy = static_cast<float>(k.fy);
  const auto cx = static_cast<float>(k.cx), cy = static_cast<float>(k.cy);
  // Depth (raw units) per grid cell, 0 where unused.
  const auto raw = [&](int gx, int gy) -> std::uint16_t {
    const int x = gx * step, y = gy * step;
    if (mask != nullptr && (*mask)(x, y) == 0) return 0;
    return depth.raw(x, y);
  };
  for (int gy = 0; gy < gh; ++gy) {
    for (int gx = 0; gx < gw; ++gx) {
      const std::uint16_t d = raw(gx, gy);
      if (d == 0) continue;
      const float z = static_cast<float>(d) * to_m;
      const float x = static_cast<float>(gx * step), y = static_cast<float>(gy * step);
      const Eigen::Vector3f p((x - cx) / fx * z, (y - cy) / fy * z, z);
      scratch.vertex_of_pixel[static_cast<std::size_t>(gy) * static_cast<std::size_t>(gw) +
                              static_cast<std::size_t>(gx)] =
          static_cast<std::int32_t>(mesh.positions.size());
      mesh.positions.push_back(R * p + t);
      if (tag) mesh.source_camera.push_back(source_camera);
    }
  }
  // Edge test: the lateral distance between neighbours is about s z / f (s pixels apart); the edge
  // is a discontinuity when |dz| tan(min angle) exceeds it.
  const float tan_min = std::tan(config.min_edge_angle_deg * std::numbers::pi_v<float> / 180.0f);
  const float lateral_per_unit = static_cast<float>(step) / fx;  // per raw unit of depth
  const auto linked = [&](std::uint16_t a, std::uint16_t b, float pixels) {
    const float dz = std::abs(static_cast<float>(a) - static_cast<float>(b));
    return dz * tan_min <= pixels * lateral_per_unit * static_cast<float>(std::min(a, b));
  };
  const auto vertex = [&](int gx, int gy) {
    return static_cast<std::uint32_t>(
        scratch.vertex_of_pixel[static_cast<std::size_t>(gy) * static_cast<std::size_t>(gw) +
                                static_cast<std::size_t>(gx)]);
  };
  constexpr float kDiag = std::numbers::sqrt2_v<float>;
  for (int gy = 0; gy + 1 < gh; ++gy) {
    for (int gx = 0; gx + 1 < gw; ++gx) {
      const std::uint16_t d00 = raw(gx, gy), d10 = raw(gx + 1, gy);
      const std::uint16_t d01 = raw(gx, gy + 1), d11 = raw(gx + 1, gy + 1);
      const bool e_top = d00 && d10 && linked(d00, d10, 1);
      const bool e_left = d00 && d01 && linked(d00, d01, 1);
      const bool e_right = d10 && d11 && linked(d10, d11, 1);
      const bool e_bottom = d01 && d11 && linked(d01, d11, 1);
      const bool e_anti = d10 && d01 && linked(d10, d01, kDiag);  // 10 - 01
      const bool e_main = d00 && d11 && linked(d00, d11, kDiag);  // 00 - 11
      // Prefer the diagonal with the smaller depth difference when both quads halves work.
      const bool anti_first =
          !e_main || (e_anti && std::abs(static_cast<int>(d10) - static_cast<int>(d01)) <=
                                    std::abs(static_cast<int>(d00) - static_cast<int>(d11)));
      if (anti_first && e_anti) {
        if (e_top && e_left)
          mesh.triangles.push_back({vertex(gx, gy), vertex(gx, gy + 1), vertex(gx + 1, gy)});
        if (e_right && e_bottom)
          mesh.triangles.push_back(
              {vertex(gx + 1, gy), vertex(gx, gy + 1), vertex(gx + 1, gy + 1)});
      } else if (e_main) {
        if (e_left && e_bottom)
          mesh.triangles.push_back({vertex(gx, gy), vertex(gx, gy + 1), vertex(gx + 1, gy + 1)});
        if (e_top && e_right)
          mesh.triangles.push_back({vertex(gx, gy), vertex(gx + 1, gy + 1), vertex(gx + 1, gy)});
      }
    }
  }
}

}  // namespace telemesh::meshing
