// A test scene for the texture stage: a 1 m x 1 m grid on the plane z = 2 facing the cameras, and
// what a pinhole camera sees of it (colour split at x = 0, and depth).
#pragma once

#include <cmath>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::texture::testing {

inline TriangleMesh Plane(int n = 40) {
  TriangleMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      m.positions.push_back({-0.5f + static_cast<float>(i) / static_cast<float>(n),
                             -0.5f + static_cast<float>(j) / static_cast<float>(n), 2.0f});
      m.normals.push_back({0, 0, -1});
    }
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const auto a = static_cast<std::uint32_t>(j * (n + 1) + i);
      const auto n1 = static_cast<std::uint32_t>(n + 1);
      m.triangles.push_back({a, a + n1, a + 1});
      m.triangles.push_back({a + 1, a + n1, a + n1 + 1});
    }
  return m;
}

inline CameraModel Camera() {
  CameraModel c;
  c.intrinsics = PinholeIntrinsics::FromFov(320, 240, 60, 45);
  return c;
}

// Colour by the side of x = 0 (or a smooth ramp when ramp is true) and depth of the plane.
inline void RenderPlane(const CameraModel& cam, const Transform3d& T_world_cam, ColorImage& color,
                        DepthImage& depth, Rgb8 left, Rgb8 right, bool ramp = false) {
  const PinholeIntrinsics& k = cam.intrinsics;
  color = ColorImage(k.width, k.height);
  depth.raw = Image<std::uint16_t>(k.width, k.height, 0);
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d ray = T_world_cam.R * cam.Unproject({u, v}, 1.0);
      const double t = (2.0 - T_world_cam.t.z()) / ray.z();
      const Eigen::Vector3d p = T_world_cam.t + t * ray;
      if (ramp) {
        const auto q = [](double x) {
          return static_cast<std::uint8_t>(std::lround(std::clamp(x, 0.0, 255.0)));
        };
        color(u, v) = {q(128 + 200 * p.x()), q(128 + 200 * p.y()), q(100)};
      } else {
        color(u, v) = p.x() > 0 ? right : left;
      }
      depth.raw(u, v) =
          static_cast<std::uint16_t>(std::lround((T_world_cam.Inverse() * p).z() * 1000));
    }
}

}  // namespace telemesh::texture::testing
