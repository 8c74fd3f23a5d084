// Test helper: exact distance from points to a triangle mesh, through core's TriangleBvh (closest
// point on the triangles: measures to the surface, not between samples, docs/benchmarks.md).
#pragma once

#include <Eigen/Core>

#include "telemesh/core/bvh.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh::testing {

class MeshDistance {
 public:
  explicit MeshDistance(const TriangleMesh& mesh) : bvh_(mesh) {}
  double operator()(const Eigen::Vector3d& p) const {
    return bvh_.Closest(p.cast<float>()).distance;
  }
  // The exact distance where it is below `max_distance`, else some distance >= max_distance (much
  // faster for points far from the mesh).
  double Within(const Eigen::Vector3d& p, double max_distance) const {
    return bvh_.ClosestWithin(p.cast<float>(), static_cast<float>(max_distance)).distance;
  }

 private:
  TriangleBvh bvh_;
};

}  // namespace telemesh::testing
