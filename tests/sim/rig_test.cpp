// Rig presets' geometry (seed 001: front and back at 2.1 m, 1.1 m high, looking at the subject;
// seed 002: desk at 1.15 m) and extrinsic perturbation.
#include <cmath>

#include <gtest/gtest.h>

#include "telemesh/sim/rig_preset.hpp"

namespace telemesh::sim {
namespace {

// Distance between the optical axis of T_world_cam and the subject's vertical axis (x = y = 0).
double AxisMissM(const Transform3d& T) {
  const Eigen::Vector3d o = T.t, d = T.R.col(2);
  const Eigen::Vector2d o2(o.x(), o.y()), d2(d.x(), d.y());
  if (d2.norm() < 1e-12) return o2.norm();
  const Eigen::Vector2d n = d2.normalized();
  const double s = -o2.dot(n);
  return (o2 + s * n).norm();
}

TEST(RigPreset, FrontBackIsTwoCamerasAt2p1mAnd1p1mLookingAtTheSubject) {
  auto poses = RigPresetPoses("front-back");
  ASSERT_TRUE(poses);
  ASSERT_EQ(poses->size(), 2u);
  for (const Transform3d& T : *poses) {
    EXPECT_NEAR(std::hypot(T.t.x(), T.t.y()), 2.1, 1e-9);
    EXPECT_NEAR(T.t.z(), 1.1, 1e-9);
    EXPECT_LT(AxisMissM(T), 1e-9);
    EXPECT_GT(T.R.col(2).dot(-T.t), 0.0);     // looks towards, not away from, the subject
    EXPECT_NEAR(T.R.col(1).z(), -1.0, 1e-9);  // level: image y is world down
  }
  // Front and back: opposite sides of the subject.
  EXPECT_NEAR((*poses)[0].t.head<2>().dot((*poses)[1].t.head<2>()), -2.1 * 2.1, 1e-9);
}

TEST(RigPreset, RingsAndDesk) {
  for (const auto& [name, n] :
       {std::pair{"ring3", 3}, std::pair{"ring4", 4}, std::pair{"desk", 1}}) {
    auto poses = RigPresetPoses(name);
    ASSERT_TRUE(poses) << name;
    ASSERT_EQ(poses->size(), static_cast<std::size_t>(n)) << name;
    for (const Transform3d& T : *poses) {
      EXPECT_LT(AxisMissM(T), 1e-9) << name;
      EXPECT_GT(T.R.col(2).dot(-T.t), 0.0) << name;
    }
  }
  EXPECT_NEAR(std::hypot((*RigPresetPoses("desk"))[0].t.x(), (*RigPresetPoses("desk"))[0].t.y()),
              1.15, 1e-9);
  EXPECT_FALSE(RigPresetPoses("ring5"));
}

TEST(RigPreset, PerturbationHasExactlyTheAskedMagnitude) {
  auto profile = GetSensorProfile("kinect-v2");
  ASSERT_TRUE(profile);
  const Rig rig = MakeRig(*profile, *RigPresetPoses("ring4"), false);
  ASSERT_TRUE(rig.Validate());
  const Rig bad = PerturbRig(rig, 0.5, 0.01, 3);
  for (std::size_t i = 0; i < rig.size(); ++i) {
    EXPECT_NEAR(RotationAngleRad(rig.sensors[i].T_rig_depth, bad.sensors[i].T_rig_depth),
                0.5 * M_PI / 180, 1e-9);
    EXPECT_NEAR(TranslationDistance(rig.sensors[i].T_rig_depth, bad.sensors[i].T_rig_depth), 0.01,
                1e-9);
  }
  // Deterministic in the seed, different across seeds.
  EXPECT_TRUE(PerturbRig(rig, 0.5, 0.01, 3)
                  .sensors[1]
                  .T_rig_depth.t.isApprox(bad.sensors[1].T_rig_depth.t));
  EXPECT_FALSE(PerturbRig(rig, 0.5, 0.01, 4)
                   .sensors[1]
                   .T_rig_depth.t.isApprox(bad.sensors[1].T_rig_depth.t));
}

}  // namespace
}  // namespace telemesh::sim
