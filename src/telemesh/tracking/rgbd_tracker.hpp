// Camera tracking for room scanning: dense RGB-D odometry of a frame against a ModelView.
// Coarse to fine over three pyramid levels, projective data association (KinectFusion, Newcombe
// et al. 2011), point-to-plane geometric residuals plus photometric residuals on intensity
// (Steinbruecker et al. 2011, Kerl et al. 2013) in one Gauss–Newton on the twist, Huber weights,
// and an optional gyro rotation prior as a residual on the rotation. A frame whose alignment fails
// the loss checks is reported lost; Relocalise then tries stored keyframes.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/registration/gauss_newton.hpp"
#include "telemesh/tracking/keyframes.hpp"
#include "telemesh/tracking/model_view.hpp"

namespace telemesh::tracking {

inline constexpr int kPyramidLevels = 3;

// Arrays indexed by pyramid level run from the finest (0, full resolution) to the coarsest (2).
struct TrackingConfig {
  std::array<int, kPyramidLevels> iterations = {4, 6, 10};
  // Level 0 uses every finest_stride-th frame pixel in x and y (1 = all). On 7-Scenes, 2 is as
  // accurate as 1 at half the cost.
  int finest_stride = 2;
  // Projective pairs farther apart than this (3D distance) are not pairs.
  std::array<float, kPyramidLevels> max_pair_distance_m = {0.05f, 0.08f, 0.12f};
  float min_depth_m = 0.1f, max_depth_m = 6.0f;  // frame depth outside is ignored
  // Residual scales: a geometric residual counts r / sigma(z), a photometric one
  // sqrt(photometric_weight) * r / intensity_sigma, and the Huber threshold is in those units.
  // sigma(z) = depth_sigma_m * max(0.5, z^2 / 1 m^2) with quadratic_depth_noise (structured light
  // and stereo), else depth_sigma_m.
  float depth_sigma_m = 0.002f;
  bool quadratic_depth_noise = true;
  float intensity_sigma = 0.05f;
  // 0 = geometry only. The photometric term is used when the frame has colour and the model has
  // intensity.
  float photometric_weight = 0.3f;
  registration::RobustKernel kernel = registration::RobustKernel::kHuber;
  float kernel_threshold = 1.345f;  // 95 % efficiency on Gaussian residuals
  double degenerate_ratio = 1e-6;   // see registration::SolveDegenerateAware
  // Level l ends on a step smaller than 2^l times these.
  double stop_rotation_rad = 2e-4, stop_translation_m = 2e-4;
  // Loss checks on the finest level at the final pose (documented in rgbd_tracker.cpp):
  std::size_t min_inliers = 1000;
  double min_inlier_ratio = 0.3;  // inliers / frame pixels with depth
  double max_rms_geometric_m = 0.02;
  double max_translation_m = 0.3;  // from the guess: more is not a hand-held camera's motion
  double max_rotation_deg = 30.0;
  int relocalise_tries = 4;  // nearest keyframes tried by Relocalise
};

// The rotation of this frame's camera in the model's reference camera frame, from integrated
// gyro, and its information 1 / sigma^2 in rad^-2 (the data terms count each pixel as an
// independent measurement with the scales above).
struct GyroPrior {
  Eigen::Matrix3d R_ref_cam = Eigen::Matrix3d::Identity();
  double weight = 0;
};

// One frame: undistorted depth in metres (0 = none), optional colour registered to depth (empty =
// none, else the same size), the depth camera's intrinsics, an optional gyro prior.
struct TrackingInput {
  ImageView<const float> depth_m;
  ImageView<const Rgb8> color;
  PinholeIntrinsics intrinsics;
  std::optional<GyroPrior> gyro;
};

enum class TrackStatus : std::uint8_t {
  kOk,
  kBadInput,           // sizes or intrinsics do not fit (message names the field and value)
  kTooFewPoints,       // fewer than min_inliers pairs
  kLowInlierRatio,     // the frame overlaps the model too little
  kHighResidual,       // pairs, but they do not agree
  kImplausibleMotion,  // the pose jumped farther from the guess than the limits
};

struct TrackResult {
  Transform3d T_world_cam;  // the estimate (the guess when the input was bad)
  bool ok = false;
  TrackStatus status = TrackStatus::kBadInput;
  // Over the finest level's pixels (every finest_stride-th) in the last pass: those with a model
  // pair closer than max_pair_distance_m[0], and their share of those with depth.
  std::size_t inliers = 0;
  double inlier_ratio = 0;
  double rms_geometric_m = 0;  // point-to-plane RMS over the inliers
  double rms_photometric = 0;  // intensity RMS over the inliers with intensity (0..1 units)
  int iterations = 0;          // Gauss–Newton iterations over all levels
  int keyframe = -1;           // Relocalise: the keyframe slot it succeeded with
  std::string message;         // why not ok (empty when ok)
};

// One tracker per scan: pyramids and per-level buffers are kept between calls, so a warm tracker
// does not allocate while the frame size stays the same. Thread-safety: one call at a time; the
// pixel loops run on `pool`, which must outlive the tracker.
class RgbdTracker {
 public:
  RgbdTracker(const TrackingConfig& config, const Parallel& pool);
  ~RgbdTracker();
  RgbdTracker(RgbdTracker&&) noexcept;
  RgbdTracker& operator=(RgbdTracker&&) noexcept;

  const TrackingConfig& config() const { return config_; }

  // The pose of `frame`'s camera in the world, aligned to `model` from T_world_guess.
  TrackResult Track(const TrackingInput& frame, const ModelView& model,
                    const Transform3d& T_world_guess);

  // After a loss: tracks `frame` against the config().relocalise_tries keyframes nearest to
  // T_world_last, each from its own pose, and returns the result with the highest inlier ratio
  // among those that pass the checks, or the best failure (ok false) when none does. The frame's
  // gyro prior is not used (it is relative to the model the caller tracked against).
  TrackResult Relocalise(const TrackingInput& frame, const KeyframeStore& keyframes,
                         const Transform3d& T_world_last);

 private:
  struct Impl;
  TrackingConfig config_;
  const Parallel* pool_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::tracking
