// Exact closest-point queries against a triangle mesh: a bounding-volume hierarchy over the
// triangles.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/geometry.hpp"

namespace telemesh::eval {

struct ClosestPoint {
  Eigen::Vector3f point = Eigen::Vector3f::Zero();  // on the surface
  float distance = 0;                               // Euclidean, >= 0
  std::uint32_t triangle = 0;                       // index into the mesh's triangles
};

// Built once per mesh (O(n log n)); immutable afterwards, so concurrent queries are safe. Keeps its
// own copy of the triangle corners, so the mesh may be destroyed after construction.
class TriangleBvh {
 public:
  // Degenerate (zero-area) triangles are kept: their closest points are still exact.
  explicit TriangleBvh(const TriangleMesh& mesh);

  bool empty() const { return tris_.empty(); }
  std::size_t size() const { return tris_.size(); }
  // Closest point on any triangle to p. Precondition: !empty().
  ClosestPoint Closest(const Eigen::Vector3f& p) const;
  // Like Closest, but may stop early and return any distance >= max_distance when the surface is
  // farther than that (for thresholded metrics). Returns the exact result when the distance is <
  // max_distance.
  ClosestPoint ClosestWithin(const Eigen::Vector3f& p, float max_distance) const;

 private:
  struct Node {
    Eigen::Vector3f lo = Eigen::Vector3f::Zero(), hi = Eigen::Vector3f::Zero();
    std::uint32_t first =
        0;  // leaf: first triangle in tris_; inner: index of the left child (right = left + 1)
    std::uint32_t count = 0;  // leaf: number of triangles; inner: 0
  };
  struct Tri {
    Eigen::Vector3f a, b, c;
    std::uint32_t id;
  };
  std::uint32_t Build(std::uint32_t begin, std::uint32_t end,
                      std::vector<Eigen::Vector3f>& centroids);

  std::vector<Node> nodes_;
  std::vector<Tri> tris_;
};

// The point of triangle abc closest to p (Ericson, Real-Time Collision Detection, 5.1.5).
Eigen::Vector3f ClosestPointOnTriangle(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                                       const Eigen::Vector3f& b, const Eigen::Vector3f& c);

}  // namespace telemesh::eval
