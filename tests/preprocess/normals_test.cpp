#include "telemesh/preprocess/normals.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

namespace telemesh::preprocess {
namespace {

// Points on a torus (major radius R around z, minor radius r) with their outward normals, jittered
// along the normal by sigma.
void SampleTorus(std::size_t n, float R, float r, float sigma, std::vector<Eigen::Vector3f>& points,
                 std::vector<Eigen::Vector3f>& truth) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 2.0f * std::numbers::pi_v<float>);
  std::normal_distribution<float> g(0.0f, sigma);
  for (std::size_t i = 0; i < n; ++i) {
    const float a = u(rng), b = u(rng);
    const Eigen::Vector3f ring(std::cos(a), std::sin(a), 0.0f);
    const Eigen::Vector3f normal = std::cos(b) * ring + std::sin(b) * Eigen::Vector3f::UnitZ();
    points.push_back(R * ring + (r + g(rng)) * normal);
    truth.push_back(normal);
  }
}

TEST(TangentPlanes, NormalsFollowTheSurfaceAndTheTreeOrientsThemOutwards) {
  std::vector<Eigen::Vector3f> points, truth, centres, normals;
  SampleTorus(40000, 0.3f, 0.08f, 0.0005f, points, truth);
  TangentPlaneScratch scratch;
  Parallel pool(2);
  ASSERT_TRUE(
      EstimateTangentPlanes(points, {.k = 10}, pool, scratch, centres, normals).has_value());
  ASSERT_EQ(normals.size(), points.size());
  std::vector<float> angle_deg;
  for (std::size_t i = 0; i < points.size(); ++i) {
    angle_deg.push_back(std::acos(std::min(1.0f, std::abs(normals[i].dot(truth[i])))) * 180.0f /
                        std::numbers::pi_v<float>);
  }
  std::nth_element(angle_deg.begin(), angle_deg.begin() + angle_deg.size() / 2, angle_deg.end());
  EXPECT_LT(angle_deg[angle_deg.size() / 2], 5.0f);
  // Centroids sit near the surface (within a fraction of the neighbour spacing).
  double off = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f ring(centres[i].x(), centres[i].y(), 0.0f);
    off += std::abs((centres[i] - 0.3f * ring.normalized()).norm() - 0.08f);
  }
  EXPECT_LT(off / static_cast<double>(points.size()), 0.002);

  const std::size_t flipped =
      OrientNormalsByTree(points, normals, Eigen::Vector3f::UnitZ(), scratch);
  EXPECT_GT(flipped, points.size() / 4);  // PCA signs are arbitrary: many had to turn
  std::size_t outward = 0;
  for (std::size_t i = 0; i < points.size(); ++i) outward += normals[i].dot(truth[i]) > 0 ? 1 : 0;
  EXPECT_GT(static_cast<double>(outward) / static_cast<double>(points.size()), 0.995);
}

TEST(TangentPlanes, TowardsTheSensor) {
  std::vector<Eigen::Vector3f> points, normals;
  for (int i = 0; i < 100; ++i) {
    points.emplace_back(0.01f * static_cast<float>(i % 10), 0.01f * static_cast<float>(i / 10),
                        1.0f);
    normals.emplace_back(0.0f, 0.0f, i % 2 ? 1.0f : -1.0f);
  }
  OrientNormalsTowards(points, normals, Eigen::Vector3f::Zero(), 0, 50);
  for (int i = 0; i < 100; ++i) {
    if (i < 50) {
      EXPECT_LT(normals[static_cast<std::size_t>(i)].z(), 0.0f) << i;
    } else {
      EXPECT_EQ(normals[static_cast<std::size_t>(i)].z(), i % 2 ? 1.0f : -1.0f) << i;
    }
  }
}

TEST(TangentPlanes, RefusesABadK) {
  std::vector<Eigen::Vector3f> points(10, Eigen::Vector3f::Zero()), centres, normals;
  TangentPlaneScratch scratch;
  const Status s = EstimateTangentPlanes(points, {.k = 2}, Parallel(1), scratch, centres, normals);
  ASSERT_FALSE(s.has_value());
  EXPECT_NE(s.error().message.find("k = 2"), std::string::npos);
}

}  // namespace
}  // namespace telemesh::preprocess
