// Ball-target calibration on the simulated studio: a 10 cm-radius ball carried through the empty
// studio (sim/scene.hpp BallCentre), seen by the noisy kinect-v2 rigs, with every camera's believed
// pose off by 5 degrees and 5 cm (PerturbRig). The acceptance: within 0.5 deg / 5 mm.
#include "telemesh/registration/ball_target.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "rig_error.hpp"
#include "telemesh/core/camera.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::registration {
namespace {

struct BallCapture {
  Rig truth, believed;
  std::vector<FrameSet> sets;
  std::vector<Eigen::Vector3d> centres;  // true ball centre (world) per set
};

BallCapture Render(const std::string& rig, int frames, int every) {
  BallCapture c;
  const Parallel pool(2);
  sim::StudioConfig cfg;
  cfg.rig = rig;
  cfg.people = 0;
  cfg.ball_radius_m = 0.10;
  cfg.color = sim::ColorMode::kNone;
  cfg.perturb_rot_deg = 5;
  cfg.perturb_trans_m = 0.05;
  auto studio = sim::Studio::Create(cfg, pool);
  EXPECT_TRUE(studio) << studio.error().ToString();
  c.truth = (*studio)->true_rig();
  c.believed = (*studio)->rig();
  c.sets.resize(static_cast<std::size_t>(frames));
  for (int i = 0; i < frames; ++i) {
    EXPECT_TRUE((*studio)->Render(i * every, pool, c.sets[static_cast<std::size_t>(i)]));
    c.centres.push_back(sim::BallCentre(
        (*studio)->scene(), static_cast<double>((*studio)->FrameTimeNs(i * every)) * 1e-9));
  }
  return c;
}

using testing::RelativeError;

TEST(BallTarget, DetectsTheBallCentreToAFewMillimetres) {
  const BallCapture c = Render("front-back", 40, 3);
  BallTargetConfig config;
  // The background: the same studio without the ball is what the calibrator's median recovers;
  // here each camera's median over the capture.
  for (std::size_t cam = 0; cam < c.truth.size(); ++cam) {
    const SensorCalibration& s = c.truth.sensors[cam];
    const auto rays = BuildRayTable(s.depth_camera);
    std::vector<const Image<std::uint16_t>*> frames;
    for (const FrameSet& set : c.sets) frames.push_back(&set.frames[cam].depth.raw);
    Image<std::uint16_t> background;
    MedianBackground(frames, background);
    BallScratch scratch;
    int found = 0;
    double worst = 0, sum = 0;
    for (std::size_t k = 0; k < c.sets.size(); ++k) {
      const auto d = DetectBall(c.sets[k].frames[cam].depth, background, rays,
                                s.depth_camera.intrinsics, config, scratch);
      if (!d) continue;
      ++found;
      const Eigen::Vector3d truth_cam = s.T_rig_depth.Inverse() * c.centres[k];
      const double e = (d->centre - truth_cam).norm();
      worst = std::max(worst, e);
      sum += e;
      EXPECT_NEAR(d->free_radius_m, 0.10, 0.02);
    }
    std::printf(
        "camera %zu: ball found in %d of %zu frames, centre error mean %.2f mm, worst %.2f mm\n",
        cam, found, c.sets.size(), 1000 * sum / std::max(found, 1), 1000 * worst);
    EXPECT_GE(found, 30) << "camera " << cam;
    EXPECT_LT(sum / std::max(found, 1), 0.003) << "camera " << cam;
    EXPECT_LT(worst, 0.008) << "camera " << cam;
  }
}

TEST(BallTarget, CalibratesTheFrontBackRigFromFiveDegreesAndFiveCentimetres) {
  const BallCapture c = Render("front-back", 90, 2);
  const auto [rot0, trans0] = RelativeError(c.believed, c.truth, 1);
  EXPECT_GT(rot0, 2.0);  // the perturbation is real
  BallCalibrator calibrator(c.believed, {});
  for (const FrameSet& s : c.sets) calibrator.Add(s);
  auto solution = calibrator.Solve(Parallel(2));
  ASSERT_TRUE(solution) << solution.error().ToString();
  const auto [rot, trans] = RelativeError(solution->rig, c.truth, 1);
  std::printf(
      "front-back: %.3f deg / %.1f mm -> %.3f deg / %.2f mm; %d positions; rms %.2f -> %.2f mm\n",
      rot0, 1000 * trans0, rot, 1000 * trans, solution->ball_positions,
      1000 * solution->cameras[1].rms_before_m, 1000 * solution->cameras[1].rms_after_m);
  EXPECT_LT(rot, 0.5);
  EXPECT_LT(trans, 0.005);
  EXPECT_GE(solution->ball_positions, 60);
  EXPECT_LT(solution->cameras[1].rms_after_m, solution->cameras[1].rms_before_m / 10);
  // The reference camera keeps its believed pose (the gauge).
  EXPECT_EQ(
      TranslationDistance(solution->rig.sensors[0].T_rig_depth, c.believed.sensors[0].T_rig_depth),
      0.0);
}

TEST(BallTarget, CalibratesTheRingOfThree) {
  const BallCapture c = Render("ring3", 90, 2);
  BallCalibrator calibrator(c.believed, {});
  for (const FrameSet& s : c.sets) calibrator.Add(s);
  auto solution = calibrator.Solve(Parallel(2));
  ASSERT_TRUE(solution) << solution.error().ToString();
  for (std::size_t i = 1; i < 3; ++i) {
    const auto [rot0, trans0] = RelativeError(c.believed, c.truth, i);
    const auto [rot, trans] = RelativeError(solution->rig, c.truth, i);
    std::printf("ring3 camera %zu: %.3f deg / %.1f mm -> %.3f deg / %.2f mm\n", i, rot0,
                1000 * trans0, rot, 1000 * trans);
    EXPECT_LT(rot, 0.5) << "camera " << i;
    EXPECT_LT(trans, 0.005) << "camera " << i;
  }
}

TEST(BallTarget, ACaptureWithoutTheBallFailsNamingTheCamera) {
  const Parallel pool(2);
  sim::StudioConfig cfg;
  cfg.people = 0;  // no ball
  cfg.color = sim::ColorMode::kNone;
  auto studio = sim::Studio::Create(cfg, pool);
  ASSERT_TRUE(studio);
  BallCalibrator calibrator((*studio)->rig(), {});
  FrameSet set;
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE((*studio)->Render(i, pool, set));
    calibrator.Add(set);
  }
  auto solution = calibrator.Solve(pool);
  ASSERT_FALSE(solution);
  EXPECT_NE(solution.error().message.find("camera 1 (cam1)"), std::string::npos)
      << solution.error().message;
}

}  // namespace
}  // namespace telemesh::registration
