// Rig calibration from a capture: each camera's depth frames become clouds with depth-grid
// normals (preprocess::PointExtractor), the clouds are voxel-downsampled, and seed 000's
// Algorithm 1 refines every camera's T_rig_depth. What `telemesh calibrate` runs.
#pragma once

#include <vector>

#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/preprocess/points.hpp"
#include "telemesh/registration/multi_view.hpp"

namespace telemesh::registration {

enum class CalibrationMethod : std::uint8_t {
  // Seed 000 as printed: every camera moves, plain least squares, one correspondence distance.
  kPublished,
  // The improvement: the reference camera fixed, Tukey kernel scaled by the MAD, correspondence
  // distance shrinking coarse to fine, normal-compatibility test, flying pixels removed, and a
  // weak prior towards the believed rig for directions the overlap leaves unconstrained.
  kRobust,
};

struct RigCalibrationConfig {
  CalibrationMethod method = CalibrationMethod::kRobust;
  double voxel_m = 0.02;         // downsampling of each camera's cloud (0 = none)
  int stride = 2;                // pixel subsampling before downsampling
  double max_distance_m = 0.15;  // first correspondence distance (the published method keeps it)
  double min_distance_m = 0.02;  // last correspondence distance (robust method)
  double tau = 0.01;
  int max_rounds = 20;
  int max_iterations = 40;  // ICP iterations per camera and round
  int reference = 0;        // camera held fixed by the robust method
  // Robust method: stiffness of the prior towards the believed extrinsics (IcpConfig::prior_ratio);
  // keeps the directions the overlap does not constrain where the rig file put them.
  double prior_ratio = 0.003;
  bool background_only = false;      // only mask-0 pixels (leave out moving people)
  bool remove_flying_pixels = true;  // preprocess::RemoveFlyingPixels before extraction
};

// The multi-view configuration a calibration config stands for (method presets applied).
MultiViewConfig ToMultiViewConfig(const RigCalibrationConfig& config);

// Accumulates the frames of a capture, then solves. Thread-safety: one call at a time.
class RigCalibrator {
 public:
  RigCalibrator(const Rig& rig, const RigCalibrationConfig& config);
  // With a multi-view configuration of one's own (instead of ToMultiViewConfig(config)).
  RigCalibrator(const Rig& rig, const RigCalibrationConfig& config,
                const MultiViewConfig& multi_view);

  // Adds the points of every frame in `set` (in each camera's own frame) to its camera's cloud.
  void Add(const FrameSet& set, const Parallel& pool);
  // Points accumulated for camera i so far.
  std::size_t points(std::size_t camera) const { return clouds_[camera].size(); }

  struct Solution {
    Rig rig;                          // the input rig with refined T_rig_depth
    MultiViewResult result;           // residuals before / after, corrections, rounds
    std::vector<std::size_t> points;  // per camera, after downsampling
  };
  // Downsamples each camera's cloud and runs Algorithm 1 from the rig's extrinsics.
  Solution Solve(const Parallel& pool) const;

 private:
  Rig rig_;
  RigCalibrationConfig config_;
  MultiViewConfig multi_view_;
  std::vector<preprocess::PointExtractor> extractors_;
  std::vector<PointCloud> clouds_;
  PointCloud scratch_;
  RGBDFrame clean_;
  Image<std::uint16_t> flying_scratch_;
};

}  // namespace telemesh::registration
