// Multi-camera refinement of a rig's extrinsics, seed 000 Algorithm 1: each camera's cloud is
// aligned by ICP to the union of the other cameras' clouds, round after round, until the relative
// change of the summed mean error falls below tau.
#pragma once

#include <span>
#include <vector>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/registration/icp.hpp"

namespace telemesh::registration {

struct MultiViewConfig {
  IcpConfig icp;        // the ICP each camera runs against the others, every round
  double tau = 0.01;    // stop when |e - e_prev| / e_prev < tau (seed 000: 0.01)
  int max_rounds = 20;  // stop anyway after this many rounds
  int reference = -1;   // camera held fixed (the gauge); -1: every camera moves, as published
  double residual_distance_m = 0.03;  // pair distance for the before/after residual reports
};

struct CameraResiduals {
  AlignmentResiduals before, after;  // against the union of the other cameras
  Transform3d correction;            // T_world_cam_after = T_world_cam_before * correction
  double correction_rot_deg = 0, correction_trans_m = 0;
};

struct MultiViewResult {
  std::vector<Transform3d> T_world_cam;  // refined poses
  std::vector<CameraResiduals> cameras;
  std::vector<double> round_error;  // e of each round: sum over cameras of ICP mean |r|
  int rounds = 0;
  bool converged = false;  // stopped by the tau rule (not by max_rounds)
};

// clouds[i]: camera i's points and normals in its own frame (normals required); T_world_cam[i]:
// its initial pose. Cameras with fewer than 6 points keep their pose. Precondition: equal sizes,
// at least two cameras.
MultiViewResult AlignMultiView(std::span<const PointCloud> clouds,
                               std::span<const Transform3d> T_world_cam,
                               const MultiViewConfig& config, const Parallel& pool);

}  // namespace telemesh::registration
