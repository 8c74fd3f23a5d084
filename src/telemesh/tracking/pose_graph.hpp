// A pose graph of keyframes (SE(3) nodes, relative-pose edges: odometry between consecutive
// keyframes, loop closures between revisits) optimised by Levenberg–Marquardt on left twists
// (Kuemmerle et al. 2011, g2o's formulation; Grisetti et al. 2010, a tutorial on graph SLAM).
#pragma once

#include <cstddef>
#include <vector>

#include "telemesh/core/transform.hpp"
#include "telemesh/registration/gauss_newton.hpp"

namespace telemesh::tracking {

// The measured pose of node `to` in node `from`'s frame, T_from_to, and its information (inverse
// covariance) on the residual [rotation (rad); translation (m)], both in `from`'s frame.
struct PoseGraphEdge {
  int from = 0, to = 0;
  Transform3d T_from_to;
  registration::Matrix6d information = registration::Matrix6d::Identity();
  // Loop closures may be wrong: a robust edge's Mahalanobis error s counts through the Cauchy
  // kernel 0.5 c^2 log(1 + s^2 / c^2) with c = robust_scale.
  bool robust = false;
};

struct PoseGraphConfig {
  int max_iterations = 30;
  double initial_lambda = 1e-4;      // LM damping, relative to H's diagonal
  double stop_relative_cost = 1e-9;  // stop when a step lowers the cost by less than this share
  double robust_scale = 3.0;         // c of the robust edges' Cauchy kernel
};

struct PoseGraphResult {
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;  // 0.5 sum r^T W r over the edges
};

// Thread-safety: none.
class PoseGraph {
 public:
  // Returns the node's id (0, 1, ...). Node 0 is held fixed (the map's origin).
  int AddNode(const Transform3d& T_world_node);
  void AddEdge(const PoseGraphEdge& edge);
  std::size_t num_nodes() const { return poses_.size(); }
  const std::vector<PoseGraphEdge>& edges() const { return edges_; }
  const Transform3d& pose(int node) const { return poses_[static_cast<std::size_t>(node)]; }
  void SetPose(int node, const Transform3d& T) { poses_[static_cast<std::size_t>(node)] = T; }

  // Moves every node but node 0 to minimise the edges' cost; returns the costs before and after.
  PoseGraphResult Optimise(const PoseGraphConfig& config = {});
  // The cost of the current poses.
  double Cost(const PoseGraphConfig& config = {}) const;

 private:
  std::vector<Transform3d> poses_;
  std::vector<PoseGraphEdge> edges_;
};

// The edge residual [log(R_err); t_err] of E = T_from_to^-1 T_from^-1 T_to (zero when the poses
// agree with the measurement).
registration::Vector6d PoseGraphResidual(const Transform3d& T_world_from,
                                         const Transform3d& T_world_to,
                                         const Transform3d& T_from_to);

}  // namespace telemesh::tracking
