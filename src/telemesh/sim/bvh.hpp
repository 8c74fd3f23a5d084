// A bounding volume hierarchy over a static triangle soup, for casting scattered rays (the Lidar):
// binned surface-area-heuristic build, stack traversal nearest child first, exact Möller–Trumbore
// hits.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/geometry.hpp"

namespace telemesh::sim {

struct RayHit {
  float t = std::numeric_limits<float>::infinity();  // distance along the (unit) direction
  std::uint32_t triangle =
      std::numeric_limits<std::uint32_t>::max();  // index in the source triangle list
  float b1 = 0, b2 = 0;  // barycentrics of the triangle's second and third vertex
  bool hit() const { return triangle != std::numeric_limits<std::uint32_t>::max(); }
};

// Thread-safety: Build once; Intersect may then be called from any number of threads.
class Bvh {
 public:
  // Builds over `triangles` of `positions` (the geometry is copied: later changes to it are not
  // seen).
  void Build(const std::vector<Eigen::Vector3f>& positions, const std::vector<Triangle>& triangles);
  // The nearest hit with t in (t_min, t_max), either side of the triangle. `dir` need not be unit;
  // t is in units of |dir|.
  RayHit Intersect(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float t_min,
                   float t_max) const;

  std::size_t nodes() const { return nodes_.size(); }
  int depth() const { return depth_; }

 private:
  struct Node {
    float lo[3];
    std::uint32_t
        first;  // leaf: first triangle slot; inner: index of the right child (left is this + 1)
    float hi[3];
    std::uint16_t count;  // triangles in a leaf, 0 for inner nodes
    std::uint16_t axis;   // split axis of an inner node
  };
  struct Tri {
    Eigen::Vector3f v0, e1, e2;
  };
  std::vector<Node> nodes_;
  std::vector<Tri> tris_;           // in leaf order
  std::vector<std::uint32_t> ids_;  // source index per slot
  int depth_ = 0;
};

}  // namespace telemesh::sim
