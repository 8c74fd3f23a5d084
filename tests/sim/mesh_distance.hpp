// Test helper: exact distance from points to a triangle mesh (closest point on triangles, Ericson 2005, 5.1.5),
// accelerated by a uniform grid of triangle bounding boxes. Measures to the surface, not between samples
// (PITFALLS.md).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/geometry.hpp"

namespace telemesh::testing {

inline Eigen::Vector3d ClosestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                              const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

class MeshDistance {
 public:
  explicit MeshDistance(const TriangleMesh& mesh, double cell = 0.03) : mesh_(mesh), cell_(cell) {
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      Aabb box;
      for (auto v : mesh.triangles[t]) box.Extend(mesh.positions[v]);
      const Eigen::Vector3i lo = Cell(box.min.cast<double>()), hi = Cell(box.max.cast<double>());
      for (int z = lo.z(); z <= hi.z(); ++z)
        for (int y = lo.y(); y <= hi.y(); ++y)
          for (int x = lo.x(); x <= hi.x(); ++x) grid_[Key(x, y, z)].push_back(t);
    }
  }
  // Distance to the nearest triangle within `cell` of p (infinity if none is that near): exact for points on or
  // near the surface, which is what the tests measure.
  double operator()(const Eigen::Vector3d& p) const {
    double best = std::numeric_limits<double>::infinity();
    const Eigen::Vector3i c = Cell(p);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const auto it = grid_.find(Key(c.x() + dx, c.y() + dy, c.z() + dz));
          if (it == grid_.end()) continue;
          for (std::size_t t : it->second) {
            const auto& tri = mesh_.triangles[t];
            const Eigen::Vector3d q = ClosestPointOnTriangle(p, mesh_.positions[tri[0]].cast<double>(),
                                                             mesh_.positions[tri[1]].cast<double>(),
                                                             mesh_.positions[tri[2]].cast<double>());
            best = std::min(best, (q - p).norm());
          }
        }
    return best <= cell_ ? best : std::numeric_limits<double>::infinity();
  }

 private:
  Eigen::Vector3i Cell(const Eigen::Vector3d& p) const {
    return {static_cast<int>(std::floor(p.x() / cell_)), static_cast<int>(std::floor(p.y() / cell_)),
            static_cast<int>(std::floor(p.z() / cell_))};
  }
  static long long Key(int x, int y, int z) {
    return (static_cast<long long>(x + 100000) * 200003 + (y + 100000)) * 200003 + (z + 100000);
  }
  const TriangleMesh& mesh_;
  double cell_;
  std::unordered_map<long long, std::vector<std::size_t>> grid_;
};

}  // namespace telemesh::testing
