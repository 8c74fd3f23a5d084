#include "telemesh/eval/surface_metrics.hpp"

#include <gtest/gtest.h>

#include "mesh_fixtures.hpp"

namespace telemesh::eval {
namespace {

TEST(SurfaceMetrics, AMeshAgainstItselfScoresZero) {
  const TriangleMesh sphere = testing::Sphere(0.5f);
  SurfaceMetricsConfig cfg;
  cfg.samples = 20000;
  const SurfaceMetrics m = CompareMeshes(sphere, sphere, cfg, Parallel(2));
  EXPECT_LT(m.chamfer_m, 1e-7);
  EXPECT_LT(m.accuracy_p90_m, 1e-7);
  ASSERT_EQ(m.scores.size(), 2u);
  EXPECT_DOUBLE_EQ(m.scores[0].fscore, 1.0);
  EXPECT_DOUBLE_EQ(m.scores[1].fscore, 1.0);
}

TEST(SurfaceMetrics, ParallelPlanesAreTheirOffsetApart) {
  // Two 1 m squares 7 mm apart: every distance is 7 mm, so F@5mm = 0 and F@1cm = 1.
  const TriangleMesh a = testing::Square(1.0f, 20, 0.0f);
  const TriangleMesh b = testing::Square(1.0f, 20, 0.007f);
  SurfaceMetricsConfig cfg;
  cfg.samples = 10000;
  const SurfaceMetrics m = CompareMeshes(a, b, cfg, Parallel(2));
  EXPECT_NEAR(m.accuracy_mean_m, 0.007, 1e-6);
  EXPECT_NEAR(m.completeness_median_m, 0.007, 1e-6);
  EXPECT_NEAR(m.chamfer_m, 0.007, 1e-6);
  EXPECT_DOUBLE_EQ(m.scores[0].fscore, 0.0);
  EXPECT_DOUBLE_EQ(m.scores[1].fscore, 1.0);
}

TEST(SurfaceMetrics, MissingPartLowersRecallNotPrecision) {
  // Prediction covers the left half of the reference square exactly.
  const TriangleMesh ref = testing::Square(1.0f, 20);
  const TriangleMesh half =
      testing::Square(0.5f, 10);  // the [0, 0.5]^2 corner: a quarter of the area
  SurfaceMetricsConfig cfg;
  cfg.samples = 40000;
  cfg.thresholds_m = {0.01};
  const SurfaceMetrics m = CompareMeshes(half, ref, cfg, Parallel(2));
  EXPECT_DOUBLE_EQ(m.scores[0].precision, 1.0);
  // Reference samples within 1 cm of the quarter: (0.51)^2 of the area.
  EXPECT_NEAR(m.scores[0].recall, 0.51 * 0.51, 0.01);
}

TEST(SurfaceMetrics, ConcentricSpheres) {
  const TriangleMesh inner = testing::Sphere(0.50f, 96, 192);
  const TriangleMesh outer = testing::Sphere(0.52f, 96, 192);
  SurfaceMetricsConfig cfg;
  cfg.samples = 20000;
  const SurfaceMetrics m = CompareMeshes(inner, outer, cfg, Parallel(2));
  // 2 cm apart up to the tessellation's sagitta (r (1 - cos(pi/192)) < 0.1 mm).
  EXPECT_NEAR(m.accuracy_mean_m, 0.02, 2e-4);
  EXPECT_NEAR(m.completeness_mean_m, 0.02, 2e-4);
}

TEST(SurfaceMetrics, SamplesAreUniformByArea) {
  TriangleMesh two = testing::Square(1.0f, 4);
  const TriangleMesh big = testing::Square(2.0f, 3, 0.0f, {5.0f, 0.0f});  // 4x the area
  const auto offset = static_cast<std::uint32_t>(two.positions.size());
  two.positions.insert(two.positions.end(), big.positions.begin(), big.positions.end());
  for (Triangle t : big.triangles)
    two.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  const PointCloud s = SampleSurface(two, 100000, 5);
  ASSERT_EQ(s.size(), 100000u);
  std::size_t in_big = 0;
  for (const auto& p : s.positions) in_big += p.x() >= 5.0f ? 1 : 0;
  EXPECT_NEAR(static_cast<double>(in_big) / 100000.0, 0.8, 0.005);
  // Deterministic for a seed.
  EXPECT_EQ(SampleSurface(two, 100, 5).positions, SampleSurface(two, 100, 5).positions);
}

}  // namespace
}  // namespace telemesh::eval
