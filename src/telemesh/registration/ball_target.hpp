// Rig calibration from a ball carried through the capture volume (a spherical target, as in Ruan &
// Huber 2014 and the wand calibrations of motion-capture rigs): every camera that sees the ball in
// a frame set measures its centre, the same 3D point; the centres of many frame sets are
// corresponding point sets between cameras, aligned in closed form (Umeyama) and jointly refined.
// Unlike ICP on the scene (rig_calibration.hpp) it needs no shared scene geometry and no initial
// guess: cameras facing each other share only the ball. What `telemesh calibrate --target ball`
// runs (docs/calibration.md).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::registration {

struct BallTargetConfig {
  // The ball's true radius. Measure it: each camera's centres move along its rays by the radius
  // error, so two facing cameras end up about twice that error apart.
  double radius_m = 0.10;
  double foreground_m = 0.05;  // a pixel nearer than the background by more than this is foreground
  int background_frames = 31;  // the background is the per-pixel median of this many frame sets
  double min_coverage = 0.35;  // blob pixels / pixels of the ball's disc at its depth, at least
  double max_coverage = 1.6;   // and at most
  double inlier_m = 0.01;      // Tukey cut-off of the sphere-fit residual |p - c| - R
  double max_rms_m = 0.006;    // a fit worse than this (inliers' RMS) is not the ball
  double radius_tolerance = 0.25;  // the radius fitted freely must be within this fraction of R
  double max_skew_ms = 4.0;        // frame sets whose cameras are further apart in time are skipped
  double pair_inlier_m = 0.02;     // RANSAC threshold on the centres' disagreement between cameras
  int reference = 0;               // camera whose believed pose is kept (the gauge)
};

// The ball as one camera saw it in one frame.
struct BallDetection {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // in the depth camera's frame, metres
  double rms_m = 0;          // residual RMS of the inliers of the fixed-radius fit
  double free_radius_m = 0;  // radius of an unconstrained fit (a check on the target and depth)
  int points = 0;            // inliers used
  double coverage = 0;       // blob pixels / pixels of the full disc
};

// Scratch of DetectBall, reused between frames.
struct BallScratch {
  std::vector<std::uint8_t> foreground;
  std::vector<std::int32_t> label;
  std::vector<std::uint32_t> stack, pixels;
  std::vector<Eigen::Vector3d> points;
  std::vector<double> weights;
};

// The per-pixel median of `frames` (all the size of the first), with "no depth" (0) counted as
// farthest: the background wherever a moving target is absent in most of them. `out` is resized.
void MedianBackground(std::span<const Image<std::uint16_t>* const> frames,
                      Image<std::uint16_t>& out);

// Finds the ball in one depth image: foreground against `background` (same size; 0 = nothing
// there), depth-connected blobs, a robust fixed-radius sphere fit per blob of plausible size; the
// best-fitting blob wins. `rays` is the camera's ray table (core/camera.hpp BuildRayTable), so
// distorted depth back-projects exactly. Empty if no blob passes every test.
std::optional<BallDetection> DetectBall(const DepthImage& depth,
                                        const Image<std::uint16_t>& background,
                                        const std::vector<Eigen::Vector2f>& rays,
                                        const PinholeIntrinsics& intrinsics,
                                        const BallTargetConfig& config, BallScratch& scratch);

// Accumulates the depth of a ball capture, then detects and solves. Thread-safety: one call at a
// time.
class BallCalibrator {
 public:
  BallCalibrator(const Rig& rig, const BallTargetConfig& config);

  // Keeps the frame set's depth (a copy) for the background and the detections. Frame sets whose
  // cameras' capture times spread beyond max_skew_ms are counted and skipped.
  void Add(const FrameSet& set);
  std::size_t frame_sets() const { return sets_.size(); }

  struct CameraReport {
    int detections = 0;         // frame sets where this camera found the ball
    int used = 0;               // of those, the ones the solution kept (inliers)
    double rms_before_m = 0;    // |T c - X| of the kept centres with the believed rig
    double rms_after_m = 0;     // and with the solved one
    double mean_fit_rms_m = 0;  // mean sphere-fit residual of its detections
    double mean_free_radius_m = 0;
    double correction_rot_deg = 0, correction_trans_m = 0;  // solved against believed, rig frame
  };
  struct Solution {
    Rig rig;  // the input rig with solved T_rig_depth (the reference camera's kept)
    std::vector<CameraReport> cameras;
    int frame_sets = 0;      // frame sets added
    int skipped_skew = 0;    // of those, skipped for their capture-time spread
    int ball_positions = 0;  // frame sets seen by two or more cameras and kept
    Eigen::Vector3d spread_m = Eigen::Vector3d::Zero();  // std. dev. of those positions along
                                                         // their principal axes, largest first
    std::vector<std::string> warnings;
  };
  // Errors (kInvalidArgument, naming the camera and counts): a camera with fewer than 4 ball
  // positions shared with the cameras already solved, or ball positions that (nearly) lie on a
  // line, which leaves the rotation about it unknown.
  Expected<Solution> Solve(const Parallel& pool) const;

 private:
  Rig rig_;
  BallTargetConfig config_;
  std::vector<std::vector<Eigen::Vector2f>> rays_;
  std::vector<std::vector<DepthImage>> depth_;      // [camera][kept set]
  std::vector<std::vector<std::uint8_t>> present_;  // [camera][kept set]
  int skipped_skew_ = 0;
  std::vector<int> sets_;  // frame-set index of each kept set
};

}  // namespace telemesh::registration
