// Test helper: exact distance from points to a triangle mesh, through eval's TriangleBvh (closest point on the
// triangles: measures to the surface, not between samples, PITFALLS.md).
#pragma once

#include <Eigen/Core>

#include "telemesh/core/geometry.hpp"
#include "telemesh/eval/triangle_bvh.hpp"

namespace telemesh::testing {

class MeshDistance {
 public:
  explicit MeshDistance(const TriangleMesh& mesh) : bvh_(mesh) {}
  double operator()(const Eigen::Vector3d& p) const { return bvh_.Closest(p.cast<float>()).distance; }

 private:
  eval::TriangleBvh bvh_;
};

}  // namespace telemesh::testing
