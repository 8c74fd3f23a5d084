// ICP on synthetic clouds with exact normals: recovery of a rigid motion, the robust kernel against
// outliers, the kd-tree against brute force, voxel downsampling, and Algorithm 1's tau stop rule.
#include "telemesh/registration/icp.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "telemesh/registration/multi_view.hpp"

namespace telemesh::registration {
namespace {

// A corner of a room (floor and two walls) with a ball and a box on the floor: every degree of
// freedom is constrained by the normals.
PointCloud CornerScene(double step_m) {
  PointCloud c;
  auto add = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& n) {
    c.positions.push_back(p.cast<float>());
    c.normals.push_back(n.normalized().cast<float>());
  };
  for (double a = -1; a <= 1; a += step_m)
    for (double b = -1; b <= 1; b += step_m) {
      add({a, b, 0}, {0, 0, 1});
      if (b >= 0) add({a, 1, b + 1}, {0, -1, 0});
      if (a >= 0) add({-1, b, a + 1}, {1, 0, 0});
    }
  const Eigen::Vector3d centre(0.2, 0.1, 0.3);
  for (double th = 0.05; th < M_PI; th += step_m / 0.3)
    for (double ph = 0; ph < 2 * M_PI; ph += step_m / (0.3 * std::sin(th))) {
      const Eigen::Vector3d n(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph),
                              std::cos(th));
      add(centre + 0.3 * n, n);
    }
  for (double a = 0; a <= 0.4; a += step_m)
    for (double b = 0; b <= 0.25; b += step_m) add({-0.6 + a, -0.5, b}, {0, -1, 0});
  return c;
}

PointCloud Moved(const PointCloud& c, const Transform3d& T) {
  PointCloud out = c;
  out.Transform(T.cast<float>());
  return out;
}

double RotErr(const Transform3d& a, const Transform3d& b) { return RotationAngleRad(a, b); }
double TransErr(const Transform3d& a, const Transform3d& b) { return TranslationDistance(a, b); }

TEST(NearestNeighbors, AgreesWithBruteForce) {
  const PointCloud c = CornerScene(0.05);
  NearestNeighbors nn;
  nn.Build(c.positions);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.2f, 1.2f);
  for (int q = 0; q < 200; ++q) {
    const Eigen::Vector3f p(u(rng), u(rng), u(rng) + 1.0f);
    float best = 1e9f;
    std::uint32_t best_i = 0;
    for (std::size_t i = 0; i < c.size(); ++i)
      if ((c.positions[i] - p).squaredNorm() < best)
        best = (c.positions[i] - p).squaredNorm(), best_i = static_cast<std::uint32_t>(i);
    std::uint32_t i = 0;
    float d2 = 0;
    ASSERT_TRUE(nn.Nearest(p, 1e9f, i, d2));
    EXPECT_FLOAT_EQ(d2, best);
    EXPECT_EQ((c.positions[i] - c.positions[best_i]).norm(), 0.0f);
    EXPECT_EQ(nn.Nearest(p, best * 0.999f, i, d2), false);
  }
}

TEST(VoxelDownsample, OnePointPerVoxelAtTheMean) {
  const PointCloud c = CornerScene(0.01);
  PointCloud d;
  VoxelDownsample(c, 0.05, d);
  EXPECT_LT(d.size(), c.size() / 10);
  EXPECT_GT(d.size(), c.size() / 60);
  ASSERT_EQ(d.normals.size(), d.size());
  for (std::size_t k = 0; k < d.size(); ++k) EXPECT_NEAR(d.normals[k].norm(), 1.0f, 1e-5f);
  // Means of floor points (away from the ball, the box and the walls) stay on the floor.
  std::size_t floor = 0;
  for (std::size_t k = 0; k < d.size(); ++k)
    if (d.positions[k].x() > 0.6f && d.positions[k].y() < -0.1f && d.positions[k].z() < 0.01f) {
      ++floor;
      EXPECT_NEAR(d.positions[k].z(), 0.0f, 1e-6f);
    }
  EXPECT_GT(floor, 100u);
}

TEST(Icp, RecoversARigidMotionOfACopy) {
  const Parallel pool(2);
  const PointCloud target = CornerScene(0.02);
  NearestNeighbors nn;
  nn.Build(target.positions);
  const Transform3d T_true = Transform3d::FromAxisAngle(Eigen::Vector3d(0.3, -0.5, 1.0),
                                                        4.0 * M_PI / 180, {0.04, -0.03, 0.02});
  // source = target seen from the moved frame: T_true * source = target.
  const PointCloud source = Moved(target, T_true.Inverse());
  IcpConfig cfg;
  const IcpResult r = AlignPointToPlane(source, target, nn, Transform3d::Identity(), cfg, pool);
  EXPECT_LT(RotErr(r.T_target_source, T_true), 1e-4);
  EXPECT_LT(TransErr(r.T_target_source, T_true), 1e-4);
  EXPECT_TRUE(r.converged);
  EXPECT_GT(r.inlier_fraction, 0.99);
  EXPECT_LT(r.rms_m, 1e-5);
  // The start was far from it.
  EXPECT_GT(TransErr(Transform3d::Identity(), T_true), 0.05);
}

TEST(Icp, RobustKernelIgnoresThirtyPercentOutliers) {
  const Parallel pool(2);
  const PointCloud target = CornerScene(0.02);
  NearestNeighbors nn;
  nn.Build(target.positions);
  const Transform3d T_true = Transform3d::FromAxisAngle(Eigen::Vector3d(1, 0.2, -0.4),
                                                        2.0 * M_PI / 180, {0.02, 0.01, -0.02});
  PointCloud source = Moved(target, T_true.Inverse());
  // 30 % of the source points pushed 2-8 cm off the surface, all to the same side (a bias that
  // least squares follows).
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.02f, 0.08f);
  std::size_t outliers = 0;
  const Transform3f Ti = T_true.Inverse().cast<float>();
  for (std::size_t k = 0; k < source.size(); ++k) {
    if (k % 10 >= 3) continue;
    source.positions[k] += Ti.Rotate(target.normals[k]) * u(rng);
    ++outliers;
  }
  ASSERT_NEAR(static_cast<double>(outliers) / static_cast<double>(source.size()), 0.3, 0.01);
  IcpConfig cfg;
  cfg.min_distance_m = cfg.max_distance_m = 0.1;  // the distance gate alone cannot reject them
  cfg.max_normal_angle_deg = 180;
  const IcpResult robust =
      AlignPointToPlane(source, target, nn, Transform3d::Identity(), cfg, pool);
  EXPECT_LT(RotErr(robust.T_target_source, T_true), 1e-3);
  EXPECT_LT(TransErr(robust.T_target_source, T_true), 1e-3);
  cfg.kernel = RobustKernel::kNone;
  const IcpResult plain = AlignPointToPlane(source, target, nn, Transform3d::Identity(), cfg, pool);
  EXPECT_GT(TransErr(plain.T_target_source, T_true), 5e-3);  // what the kernel saves us from
  cfg.kernel = RobustKernel::kHuber;
  cfg.kernel_sigmas = 1.345;
  const IcpResult huber = AlignPointToPlane(source, target, nn, Transform3d::Identity(), cfg, pool);
  EXPECT_LT(TransErr(huber.T_target_source, T_true), TransErr(plain.T_target_source, T_true) / 2);
}

TEST(MultiView, AlgorithmOneStopsByTheTauRule) {
  const Parallel pool(2);
  const PointCloud scene = CornerScene(0.02);
  // Three cameras see the same scene with independent 2 mm noise; cameras 1 and 2 start misplaced.
  std::vector<Transform3d> truth = {
      Transform3d::Identity(),
      Transform3d::FromAxisAngle(Eigen::Vector3d(0, 0, 1), 0.8, {1.0, 0.5, 0.3}),
      Transform3d::FromAxisAngle(Eigen::Vector3d(0, 0, 1), -0.8, {-0.5, 1.0, 0.2})};
  std::vector<Transform3d> initial = truth;
  initial[1] =
      truth[1] * Transform3d::FromAxisAngle(Eigen::Vector3d(1, 1, 0), 0.05, {0.03, -0.02, 0.01});
  initial[2] =
      truth[2] * Transform3d::FromAxisAngle(Eigen::Vector3d(0, 1, 1), -0.04, {-0.02, 0.02, 0.03});
  std::mt19937 rng(11);
  std::normal_distribution<float> noise(0.0f, 0.002f);
  std::vector<PointCloud> clouds;
  for (const Transform3d& T : truth) {
    PointCloud c = Moved(scene, T.Inverse());
    for (auto& p : c.positions) p += Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
    clouds.push_back(std::move(c));
  }
  MultiViewConfig cfg;
  cfg.tau = 0.01;
  cfg.max_rounds = 30;
  const MultiViewResult r = AlignMultiView(clouds, initial, cfg, pool);
  ASSERT_TRUE(r.converged);
  ASSERT_EQ(static_cast<int>(r.round_error.size()), r.rounds);
  ASSERT_GE(r.rounds, 2);
  EXPECT_LT(r.rounds, cfg.max_rounds);
  // It stopped at the first round whose relative change is below tau, not before, not after.
  for (int k = 1; k < r.rounds; ++k) {
    const double v = std::abs(r.round_error[k] - r.round_error[k - 1]) / r.round_error[k - 1];
    if (k + 1 < r.rounds) {
      EXPECT_GE(v, cfg.tau) << k;
    } else {
      EXPECT_LT(v, cfg.tau);
    }
  }
  // The relative poses are right (every camera moves in the published algorithm: compare to camera
  // 0).
  for (int i = 1; i < 3; ++i) {
    const Transform3d rel = r.T_world_cam[0].Inverse() * r.T_world_cam[i];
    EXPECT_LT(RotErr(rel, truth[i]), 0.2 * M_PI / 180) << i;
    EXPECT_LT(TransErr(rel, truth[i]), 2e-3) << i;
    EXPECT_LT(r.cameras[i].after.rms_m, r.cameras[i].before.rms_m) << i;
    EXPECT_GT(r.cameras[i].after.inlier_fraction, r.cameras[i].before.inlier_fraction) << i;
  }
  // A tighter tau needs at least as many rounds.
  cfg.tau = 1e-4;
  const MultiViewResult tight = AlignMultiView(clouds, initial, cfg, pool);
  EXPECT_GE(tight.rounds, r.rounds);
  // With a reference camera, it keeps its pose exactly.
  cfg.tau = 0.01;
  cfg.reference = 0;
  const MultiViewResult fixed = AlignMultiView(clouds, initial, cfg, pool);
  EXPECT_EQ(fixed.T_world_cam[0].t, initial[0].t);
  EXPECT_EQ(fixed.cameras[0].correction_trans_m, 0.0);
  EXPECT_LT(TransErr(fixed.T_world_cam[1], truth[1]), 2e-3);
}

}  // namespace
}  // namespace telemesh::registration
