// The parametric person: height as asked, a closed surface, sane skin weights, motions that move
// it.
#include <cmath>
#include <map>

#include <gtest/gtest.h>

#include "telemesh/sim/body.hpp"

namespace telemesh::sim {
namespace {

TEST(Body, HeightIsAsAskedFrom1p6To1p9m) {
  const Parallel pool(2);
  for (const double h : {1.6, 1.9}) {
    BodyParams p;
    p.height_m = h;
    auto body = BuildBody(p, pool);
    ASSERT_TRUE(body) << body.error().ToString();
    const Aabb box = body->rest.Bounds();
    EXPECT_NEAR(box.max.z() - std::max(0.0f, box.min.z()), h, 0.02 * h);
    EXPECT_NEAR(box.min.z(), 0.0, 0.01);  // standing on the floor
  }
}

TEST(Body, SurfaceIsClosedAndWeightsSumToOne) {
  const Parallel pool(2);
  auto body = BuildBody({}, pool);
  ASSERT_TRUE(body);
  EXPECT_GT(body->rest.num_vertices(), 10000u);
  ASSERT_TRUE(body->rest.Validate());
  // Closed: every undirected edge is used an even number of times, and as often in each direction.
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
  for (const Triangle& t : body->rest.triangles)
    for (int e = 0; e < 3; ++e) directed[{t[e], t[(e + 1) % 3]}] += 1;
  std::size_t unmatched = 0;
  for (const auto& [edge, count] : directed) {
    const auto it = directed.find({edge.second, edge.first});
    if (it == directed.end() || it->second != count) ++unmatched;
  }
  EXPECT_EQ(unmatched, 0u);
  for (const auto& w : body->weights) EXPECT_NEAR(w[0] + w[1] + w[2] + w[3], 1.0f, 1e-5f);
  EXPECT_NEAR(body->rest.Area(), 1.9, 0.4);  // an adult's skin area is about 1.9 m^2 (Du Bois)
}

TEST(Body, TurnMakesAFullTurnIn10Seconds) {
  const Parallel pool(1);
  auto body = BuildBody({}, pool);
  ASSERT_TRUE(body);
  // The pelvis bone's rotation about z: 90 degrees after 2.5 s (the idle sway adds at most a few
  // degrees).
  const Pose p0 = ComputePose(*body, Motion::kTurn, 0.0, Transform3d::Identity());
  const Pose p1 = ComputePose(*body, Motion::kTurn, 2.5, Transform3d::Identity());
  const Eigen::Vector3f f0 = p0[kPelvis].R * Eigen::Vector3f(0, -1, 0),
                        f1 = p1[kPelvis].R * Eigen::Vector3f(0, -1, 0);
  const float angle = std::atan2(f0.cross(f1).z(), f0.dot(f1)) * 180.0f / 3.14159265f;
  EXPECT_NEAR(angle, 90.0f, 6.0f);
}

TEST(Body, WaveRaisesTheRightHandAboveTheHead) {
  const Parallel pool(1);
  auto body = BuildBody({}, pool);
  ASSERT_TRUE(body);
  const Pose pose = ComputePose(*body, Motion::kWave, 1.0, Transform3d::Identity());
  TriangleMesh posed;
  SkinBody(*body, pose, pool, posed);
  float hand_top = -1, head_top = -1;
  for (std::size_t i = 0; i < posed.positions.size(); ++i) {
    if (body->bones[i][0] == kHandR && body->weights[i][0] > 0.9f)
      hand_top = std::max(hand_top, posed.positions[i].z());
    if (body->bones[i][0] == kHead) head_top = std::max(head_top, posed.positions[i].z());
  }
  EXPECT_GT(hand_top, head_top - 0.1f);
  EXPECT_FALSE(ParseMotion("dance"));
}

}  // namespace
}  // namespace telemesh::sim
