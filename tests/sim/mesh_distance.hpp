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

 private:
  TriangleBvh bvh_;
};

}  // namespace telemesh::testing
