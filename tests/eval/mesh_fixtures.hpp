// Analytic test meshes.
#pragma once

#include <cmath>

#include "telemesh/core/geometry.hpp"

namespace telemesh::eval::testing {

// A UV sphere of `radius` around `center`, with `rings` x `segments` quads split into triangles.
inline TriangleMesh Sphere(float radius, int rings = 64, int segments = 128,
                           Eigen::Vector3f center = Eigen::Vector3f::Zero()) {
  TriangleMesh m;
  const double pi = 3.14159265358979323846;
  for (int r = 0; r <= rings; ++r) {
    const double theta = pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double phi = 2 * pi * s / segments;
      m.positions.push_back(
          center + radius * Eigen::Vector3f(static_cast<float>(std::sin(theta) * std::cos(phi)),
                                            static_cast<float>(std::sin(theta) * std::sin(phi)),
                                            static_cast<float>(std::cos(theta))));
    }
  }
  auto id = [&](int r, int s) { return static_cast<std::uint32_t>(r * segments + (s % segments)); };
  for (int r = 0; r < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      m.triangles.push_back({id(r, s), id(r + 1, s), id(r + 1, s + 1)});
      m.triangles.push_back({id(r, s), id(r + 1, s + 1), id(r, s + 1)});
    }
  }
  return m;
}

// An axis-aligned square in the z = z0 plane, side `size`, split into n x n cells.
inline TriangleMesh Square(float size, int n, float z0 = 0,
                           Eigen::Vector2f origin = Eigen::Vector2f::Zero()) {
  TriangleMesh m;
  for (int y = 0; y <= n; ++y)
    for (int x = 0; x <= n; ++x)
      m.positions.emplace_back(origin.x() + size * static_cast<float>(x) / static_cast<float>(n),
                               origin.y() + size * static_cast<float>(y) / static_cast<float>(n),
                               z0);
  auto id = [&](int x, int y) { return static_cast<std::uint32_t>(y * (n + 1) + x); };
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      m.triangles.push_back({id(x, y), id(x + 1, y), id(x + 1, y + 1)});
      m.triangles.push_back({id(x, y), id(x + 1, y + 1), id(x, y + 1)});
    }
  return m;
}

}  // namespace telemesh::eval::testing
