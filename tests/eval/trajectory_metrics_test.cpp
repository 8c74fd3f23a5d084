#include "telemesh/eval/trajectory_metrics.hpp"

#include <gtest/gtest.h>

#include <random>

namespace telemesh::eval {
namespace {

std::vector<TimedPose> Circle(int n) {
  std::vector<TimedPose> poses;
  for (int i = 0; i < n; ++i) {
    const double a = 0.05 * i;
    poses.push_back(
        {i / 30.0, Transform3d::FromAxisAngle({0, 0, 1}, a, {std::cos(a), std::sin(a), 0.1 * a})});
  }
  return poses;
}

TEST(Trajectory, RigidlyMovedCopyHasZeroErrorAfterAlignment) {
  const auto ref = Circle(100);
  const Transform3d offset = Transform3d::FromAxisAngle({0, 1, 0}, 0.4, {3, 2, 1});
  std::vector<TimedPose> est;
  for (const auto& p : ref) est.push_back({p.t_s + 0.001, offset * p.T_world_cam});
  auto m = CompareTrajectories(est, ref);
  ASSERT_TRUE(m) << m.error().message;
  EXPECT_EQ(m->matched, 100u);
  EXPECT_LT(m->ate_rmse_m, 1e-9);
  EXPECT_LT(m->rpe_trans_rmse_m, 1e-9);
  EXPECT_LT((m->T_ref_est * offset).t.norm(), 1e-9);  // the alignment is the inverse offset
  // Without alignment the offset shows.
  TrajectoryConfig none;
  none.alignment = Alignment::kNone;
  EXPECT_GT(CompareTrajectories(est, ref, none)->ate_rmse_m, 1.0);
}

TEST(Trajectory, KnownPositionNoiseGivesItsRms) {
  const auto ref = Circle(2000);
  std::mt19937 rng(2);
  std::normal_distribution<double> g(0, 0.01);
  std::vector<TimedPose> est = ref;
  for (auto& p : est) p.T_world_cam.t += Eigen::Vector3d(g(rng), g(rng), g(rng));
  auto m = CompareTrajectories(est, ref);
  ASSERT_TRUE(m);
  // RMS of a 3-D isotropic Gaussian of sigma 1 cm is sqrt(3) cm (alignment absorbs a little of it).
  EXPECT_NEAR(m->ate_rmse_m, 0.01 * std::sqrt(3.0), 0.0008);
  // Consecutive relative errors: difference of two independent noises, RMS sqrt(6) cm.
  EXPECT_NEAR(m->rpe_trans_rmse_m, 0.01 * std::sqrt(6.0), 0.0012);
}

TEST(Trajectory, ScaleDriftNeedsSimilarityAlignment) {
  const auto ref = Circle(100);
  std::vector<TimedPose> est = ref;
  for (auto& p : est) p.T_world_cam.t *= 0.5;
  TrajectoryConfig sim;
  sim.alignment = Alignment::kSimilarity;
  auto m = CompareTrajectories(est, ref, sim);
  ASSERT_TRUE(m);
  EXPECT_NEAR(m->scale, 2.0, 1e-9);
  EXPECT_LT(m->ate_rmse_m, 1e-9);
  EXPECT_GT(CompareTrajectories(est, ref)->ate_rmse_m, 0.1);
}

TEST(Trajectory, TooFewMatchesIsAnError) {
  const auto ref = Circle(10);
  std::vector<TimedPose> est = ref;
  for (auto& p : est) p.t_s += 100;
  auto m = CompareTrajectories(est, ref);
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().message,
            "only 0 of 10 estimated poses match a reference pose within 0.02 s (10 reference "
            "poses); at least 3 "
            "are needed");
}

}  // namespace
}  // namespace telemesh::eval
