// Trajectory accuracy as the TUM RGB-D benchmark defines it: absolute trajectory error after a
// rigid (or similarity) alignment, and relative pose error over a fixed frame offset.
#pragma once

#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/alignment.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::eval {

struct TimedPose {
  double t_s = 0;
  Transform3d T_world_cam;
};

enum class Alignment { kNone, kRigid, kSimilarity };

struct TrajectoryConfig {
  double max_time_difference_s = 0.02;  // association of estimate to reference by nearest timestamp
  Alignment alignment = Alignment::kRigid;
  int rpe_delta_frames = 1;  // RPE over pairs of matched poses this many matches apart
};

struct TrajectoryMetrics {
  std::size_t matched = 0;
  double ate_rmse_m = 0, ate_mean_m = 0, ate_median_m = 0, ate_max_m = 0;
  double rpe_trans_rmse_m = 0;  // RMSE of the translational relative error
  double rpe_rot_rmse_deg = 0;
  Transform3d T_ref_est;  // the alignment applied to the estimate
  double scale = 1;       // similarity scale (1 unless kSimilarity)
};

// Errors: fewer than 3 matched poses (kInvalidArgument, naming the counts).
Expected<TrajectoryMetrics> CompareTrajectories(std::span<const TimedPose> estimate,
                                                std::span<const TimedPose> reference,
                                                const TrajectoryConfig& config = {});

}  // namespace telemesh::eval
