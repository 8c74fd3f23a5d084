// Rig calibration on the simulated studio: the front-back kinect-v2 rig with sensor noise, camera
// 1's believed extrinsics off by 5 degrees and 5 cm. In this rig the two views share almost only
// the floor (docs/calibration.md: 97 % of the overlapping voxels at the true poses), which fixes
// camera 1's height and tilt but not its position and heading in the floor plane; the tests assert
// what the geometry allows: no drift from the true rig, the tilt corrected, residuals down, and
// the robust method ahead of the published one on the same input. The 0.5 deg / 5 mm
// acceptance is NOT met on this rig (see docs/calibration.md).
#include "telemesh/registration/rig_calibration.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include <gtest/gtest.h>

#include "rig_error.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::registration {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Capture {
  Rig truth, believed;
  std::vector<FrameSet> sets;
};

// Renders `frames` frame sets of the noisy studio; camera 1's believed pose is the true one moved
// by 5 degrees and 5 cm (in its own frame, as PerturbRig does).
const Capture& StudioCapture() {
  static const Capture capture = [] {
    Capture c;
    const Parallel pool(2);
    sim::StudioConfig cfg;  // front-back, kinect-v2, noise on, wave
    cfg.color = sim::ColorMode::kNone;
    auto studio = sim::Studio::Create(cfg, pool);
    EXPECT_TRUE(studio) << studio.error().ToString();
    c.truth = (*studio)->true_rig();
    c.believed = c.truth;
    const Transform3d delta =
        Transform3d::FromAxisAngle(Eigen::Vector3d(0.3, 0.8, -0.5), 5.0 * kDeg,
                                   0.05 * Eigen::Vector3d(1, -1, 0.5).normalized());
    c.believed.sensors[1].T_rig_depth = c.truth.sensors[1].T_rig_depth * delta;
    c.sets.resize(3);
    for (int i = 0; i < 3; ++i) EXPECT_TRUE((*studio)->Render(i * 10, pool, c.sets[i]));
    return c;
  }();
  return capture;
}

using testing::RelativeError;

// Tilt error of camera 1: the angle by which its error rotation tips the world's vertical (the
// part of the rotation the shared floor observes), degrees.
double TiltError(const Rig& estimate, const Rig& truth) {
  const Eigen::Matrix3d E =
      estimate.sensors[1].T_rig_depth.R * truth.sensors[1].T_rig_depth.R.transpose();
  return std::acos(std::min(1.0, (E * Eigen::Vector3d::UnitZ()).z())) / kDeg;
}

RigCalibrator::Solution Calibrate(const Rig& start, const RigCalibrationConfig& cfg, int frames) {
  const Capture& c = StudioCapture();
  const Parallel pool(2);
  RigCalibrator cal(start, cfg);
  for (int i = 0; i < frames; ++i) cal.Add(c.sets[static_cast<std::size_t>(i)], pool);
  return cal.Solve(pool);
}

TEST(RigCalibration, DoesNotDriftFromTheTrueRig) {
  const Capture& c = StudioCapture();
  const RigCalibrator::Solution s = Calibrate(c.truth, {}, 1);
  const auto [rot, trans] = RelativeError(s.rig, c.truth);
  std::printf("from the true rig: %.3f deg, %.2f mm after %d rounds\n", rot, 1000 * trans,
              s.result.rounds);
  // A correct rig stays inside the tolerance (0.5 deg / 5 mm).
  EXPECT_LT(rot, 0.3);
  EXPECT_LT(trans, 0.005);
  EXPECT_TRUE(s.result.converged);
}

TEST(RigCalibration, FromFiveDegreesAndFiveCentimetresTheTiltIsCorrected) {
  const Capture& c = StudioCapture();
  const auto [rot0, trans0] = RelativeError(c.believed, c.truth);
  ASSERT_NEAR(rot0, 5.0, 1e-6);
  ASSERT_NEAR(trans0, 0.05, 1e-6);
  const double tilt0 = TiltError(c.believed, c.truth);
  const RigCalibrator::Solution s = Calibrate(c.believed, {}, 1);
  const auto [rot, trans] = RelativeError(s.rig, c.truth);
  const double tilt = TiltError(s.rig, c.truth);
  std::printf(
      "robust, 1 frame: %.3f deg (tilt %.3f -> %.3f), %.2f mm after %d rounds (%zu + %zu points)\n",
      rot, tilt0, tilt, 1000 * trans, s.result.rounds, s.points[0], s.points[1]);
  EXPECT_LT(tilt, tilt0 / 3);
  EXPECT_LT(rot, rot0);
  EXPECT_LT(trans, trans0);
  EXPECT_TRUE(s.result.converged);
  // The reference camera did not move.
  EXPECT_EQ(s.rig.sensors[0].T_rig_depth.t, c.believed.sensors[0].T_rig_depth.t);
  EXPECT_EQ(s.result.cameras[0].correction_rot_deg, 0.0);
  // Residuals against the other camera fall.
  const CameraResiduals& r1 = s.result.cameras[1];
  EXPECT_LT(r1.after.rms_m, r1.before.rms_m);
  EXPECT_GT(r1.correction_rot_deg, 0.3);
}

TEST(RigCalibration, ThePublishedMethodOnTheSameInput) {
  const Capture& c = StudioCapture();
  const RigCalibrator::Solution robust = Calibrate(c.believed, {}, 1);
  RigCalibrationConfig published;
  published.method = CalibrationMethod::kPublished;
  const RigCalibrator::Solution paper = Calibrate(c.believed, published, 1);
  const auto [rotr, transr] = RelativeError(robust.rig, c.truth);
  const auto [rotp, transp] = RelativeError(paper.rig, c.truth);
  std::printf("robust: %.3f deg, %.2f mm, tilt %.3f deg, %d rounds\n", rotr, 1000 * transr,
              TiltError(robust.rig, c.truth), robust.result.rounds);
  std::printf("published: %.3f deg, %.2f mm, tilt %.3f deg, %d rounds\n", rotp, 1000 * transp,
              TiltError(paper.rig, c.truth), paper.result.rounds);
  // The published method moves every camera (no reference is fixed).
  EXPECT_GT(paper.result.cameras[0].correction_rot_deg, 0.0);
  EXPECT_LT(rotr, rotp);
  EXPECT_LT(transr, transp);
}

}  // namespace
}  // namespace telemesh::registration
