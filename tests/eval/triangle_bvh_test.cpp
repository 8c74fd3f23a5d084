#include "telemesh/eval/triangle_bvh.hpp"

#include <gtest/gtest.h>

#include <random>

#include "mesh_fixtures.hpp"

namespace telemesh::eval {
namespace {

// Minimum distance from p to a dense barycentric grid on the triangle: an upper bound on the exact
// distance that converges to it as the grid refines.
float GridDistance(const Eigen::Vector3f& p, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                   const Eigen::Vector3f& c, int n) {
  float best = std::numeric_limits<float>::max();
  for (int i = 0; i <= n; ++i)
    for (int j = 0; i + j <= n; ++j) {
      const float u = static_cast<float>(i) / static_cast<float>(n),
                  v = static_cast<float>(j) / static_cast<float>(n);
      best = std::min(best, (a + u * (b - a) + v * (c - a) - p).norm());
    }
  return best;
}

TEST(TriangleBvh, ClosestPointOnTriangleIsExactInEveryRegion) {
  const Eigen::Vector3f a(0, 0, 0), b(1, 0, 0), c(0.3f, 0.8f, 0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 2.0f);
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3f p(u(rng), u(rng), 0.5f * u(rng));
    const Eigen::Vector3f q = ClosestPointOnTriangle(p, a, b, c);
    const float exact = (q - p).norm();
    const float grid = GridDistance(p, a, b, c, 200);
    // The grid can only be farther; with 1/200 spacing it is within 0.005 of the truth.
    EXPECT_LE(exact, grid + 1e-5f);
    EXPECT_GE(exact, grid - 0.006f);
  }
}

TEST(TriangleBvh, DegenerateTriangleGivesTheClosestEdgePoint) {
  const Eigen::Vector3f a(0, 0, 0), b(1, 0, 0), c(2, 0, 0);
  const Eigen::Vector3f q = ClosestPointOnTriangle({1.5f, 1.0f, 0}, a, b, c);
  EXPECT_LT((q - Eigen::Vector3f(1.5f, 0, 0)).norm(), 1e-6f);
}

TEST(TriangleBvh, MatchesBruteForceOnASphere) {
  const TriangleMesh sphere = testing::Sphere(1.0f, 24, 48);
  const TriangleBvh bvh(sphere);
  EXPECT_EQ(bvh.size(), sphere.triangles.size());
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  for (int k = 0; k < 500; ++k) {
    const Eigen::Vector3f p(u(rng), u(rng), u(rng));
    float brute = std::numeric_limits<float>::max();
    for (const Triangle& t : sphere.triangles) {
      const auto& A = sphere.positions[t[0]];
      const auto& B = sphere.positions[t[1]];
      const auto& C = sphere.positions[t[2]];
      brute = std::min(brute, (ClosestPointOnTriangle(p, A, B, C) - p).norm());
    }
    const ClosestPoint cp = bvh.Closest(p);
    ASSERT_NEAR(cp.distance, brute, 1e-6f);
    ASSERT_NEAR((cp.point - p).norm(), cp.distance, 1e-5f);
  }
}

TEST(TriangleBvh, ClosestWithinIsExactBelowTheBound) {
  const TriangleMesh square = testing::Square(1.0f, 10);
  const TriangleBvh bvh(square);
  EXPECT_NEAR(bvh.ClosestWithin({0.5f, 0.5f, 0.004f}, 0.01f).distance, 0.004f, 1e-7f);
  EXPECT_GE(bvh.ClosestWithin({0.5f, 0.5f, 0.5f}, 0.01f).distance, 0.01f);
}

}  // namespace
}  // namespace telemesh::eval
