// Tangent planes of an unorganized point cloud, as Hoppe et al. 1992 (seed 000 Algorithm 2 steps
// 1-3): each point's k nearest neighbours (a kd-tree) give a plane through their centroid with the
// normal of least variance; the normals are then made consistent, either as Hoppe does — a minimum
// spanning tree over the neighbour graph weighted 1 - |n_i . n_j|, walked from the point highest
// along `up` with its normal turned up, flipping each normal to agree with its parent — or, when
// the sensor of every point is known, by turning each normal towards its sensor.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::preprocess {

struct TangentPlaneConfig {
  int k = 10;  // neighbours per point, the point included (Hoppe's k; 3 to 64)
};

// Reused between frames: the kd-tree, the neighbour lists and the tree walk's queue.
class TangentPlaneScratch {
 public:
  TangentPlaneScratch();
  ~TangentPlaneScratch();
  TangentPlaneScratch(TangentPlaneScratch&&) noexcept;
  TangentPlaneScratch& operator=(TangentPlaneScratch&&) noexcept;

  struct Impl;
  std::unique_ptr<Impl> impl;
};

// For each point: `centres` = the centroid of its k nearest neighbours, `normals` = the unit
// normal of their least-squares plane, with an arbitrary sign. Fails on k out of range.
Status EstimateTangentPlanes(std::span<const Eigen::Vector3f> points,
                             const TangentPlaneConfig& config, const Parallel& pool,
                             TangentPlaneScratch& scratch, std::vector<Eigen::Vector3f>& centres,
                             std::vector<Eigen::Vector3f>& normals);

// Hoppe's orientation over the neighbour graph of the last EstimateTangentPlanes (same points):
// one tree per connected part of the graph, each rooted at its point highest along `up`.
// Returns the number of normals flipped.
std::size_t OrientNormalsByTree(std::span<const Eigen::Vector3f> points,
                                std::span<Eigen::Vector3f> normals, const Eigen::Vector3f& up,
                                TangentPlaneScratch& scratch);

// Turns normals [begin, end) towards `viewpoint` (the sensor that measured those points).
void OrientNormalsTowards(std::span<const Eigen::Vector3f> points,
                          std::span<Eigen::Vector3f> normals, const Eigen::Vector3f& viewpoint,
                          std::size_t begin, std::size_t end);

}  // namespace telemesh::preprocess
