// The one bounding volume hierarchy over a static triangle soup: ray casting for the simulator
// (the Lidar) and exact closest-point queries for the surface metrics, over one node layout.
// Binned surface-area-heuristic build; nearest-child-first stack traversals; Möller–Trumbore hits;
// closest points by Ericson's Voronoi-region test.
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/geometry.hpp"

namespace telemesh {

struct RayHit {
  float t = std::numeric_limits<float>::infinity();  // distance along the direction, in |dir|
  std::uint32_t triangle =
      std::numeric_limits<std::uint32_t>::max();  // index in the source triangle list
  float b1 = 0, b2 = 0;  // barycentrics of the triangle's second and third vertex
  bool hit() const { return triangle != std::numeric_limits<std::uint32_t>::max(); }
};

struct ClosestPoint {
  Eigen::Vector3f point = Eigen::Vector3f::Zero();  // on the surface
  float distance = 0;                               // Euclidean, >= 0
  std::uint32_t triangle = 0;                       // index in the source triangle list
};

// Built once (O(n log n)); immutable afterwards, so any number of threads may query it at once.
// Keeps its own copy of the triangle corners: the mesh may change or go after Build.
// Degenerate (zero-area) triangles are kept: rays pass them, their closest points are still exact.
class TriangleBvh {
 public:
  TriangleBvh() = default;
  explicit TriangleBvh(const TriangleMesh& mesh) { Build(mesh.positions, mesh.triangles); }
  // Replaces the hierarchy with one over `triangles` of `positions`.
  void Build(std::span<const Eigen::Vector3f> positions, std::span<const Triangle> triangles);

  bool empty() const { return tris_.empty(); }
  std::size_t size() const { return tris_.size(); }
  std::size_t nodes() const { return nodes_.size(); }
  int depth() const { return depth_; }

  // The nearest hit with t in (t_min, t_max), either side of the triangle; no hit (t = inf) when
  // empty. `dir` need not be unit; t is in units of |dir|.
  RayHit Intersect(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float t_min,
                   float t_max) const;
  // The closest point on any triangle to p; distance = inf when empty.
  ClosestPoint Closest(const Eigen::Vector3f& p) const;
  // Like Closest, but may stop early and return any distance >= max_distance when the surface is
  // farther than that (for thresholded metrics). Exact when the distance is < max_distance.
  ClosestPoint ClosestWithin(const Eigen::Vector3f& p, float max_distance) const;

 private:
  struct Node {
    float lo[3];
    std::uint32_t first;  // leaf: first triangle slot; inner: right child (left is this + 1)
    float hi[3];
    std::uint16_t count;  // triangles in a leaf, 0 for inner nodes
    std::uint16_t axis;   // split axis of an inner node
  };
  // The corners as given (rays derive the edges, closest points the corners, both bit-exactly).
  struct Tri {
    Eigen::Vector3f a, b, c;
  };
  std::vector<Node> nodes_;
  std::vector<Tri> tris_;           // in leaf order
  std::vector<std::uint32_t> ids_;  // source index per slot
  int depth_ = 0;
};

// The point of triangle abc closest to p (Ericson, Real-Time Collision Detection, 5.1.5); on a
// degenerate triangle, the closest point of its three edges.
Eigen::Vector3f ClosestPointOnTriangle(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                                       const Eigen::Vector3f& b, const Eigen::Vector3f& c);

}  // namespace telemesh
