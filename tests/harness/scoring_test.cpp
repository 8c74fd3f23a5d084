#include "telemesh/harness/scoring.hpp"

#include <gtest/gtest.h>

#include "eval/mesh_fixtures.hpp"

namespace telemesh::harness {
namespace {

// A 1 m square at height z, 20 x 20 quads.
TriangleMesh Square(float z) { return eval::testing::Square(1.0f, 20, z); }

double Metric(const BenchReport& report, const std::string& metric) {
  const BenchRecord* r = report.Find("c", "s", metric, "v");
  EXPECT_NE(r, nullptr) << metric;
  return r != nullptr ? r->value : -1;
}

TEST(ScoreSum, AMeshAgainstItselfScoresPerfectly) {
  const Parallel pool(2);
  const TriangleMesh m = Square(0);
  ScoreSum s;
  s.Add(m, m, m, pool);
  BenchReport report("t");
  s.Report(report, "c", "s", "v");
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_5mm"), 1);
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_1cm"), 1);
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_1cm_visible"), 1);
  EXPECT_LT(Metric(report, "chamfer_mm"), 1e-3);
  EXPECT_LT(Metric(report, "accuracy_mm"), 1e-3);
  EXPECT_LT(Metric(report, "completeness_mm_visible"), 1e-3);
}

// Shifted 7 mm along its normal, every point of either is 7 mm from the other: Chamfer 7 mm, no
// point within 5 mm, every point within 1 cm.
TEST(ScoreSum, AShiftedCopyScoresTheShift) {
  const Parallel pool(2);
  const TriangleMesh truth = Square(0);
  const TriangleMesh shifted = Square(0.007f);
  ScoreSum s;
  s.Add(shifted, truth, truth, pool);
  BenchReport report("t");
  s.Report(report, "c", "s", "v");
  EXPECT_NEAR(Metric(report, "chamfer_mm"), 7, 1e-3);
  EXPECT_NEAR(Metric(report, "accuracy_mm"), 7, 1e-3);
  EXPECT_NEAR(Metric(report, "accuracy_median_mm"), 7, 1e-3);
  EXPECT_NEAR(Metric(report, "completeness_mm"), 7, 1e-3);
  EXPECT_NEAR(Metric(report, "chamfer_mm_visible"), 7, 1e-3);
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_5mm"), 0);
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_1cm"), 1);
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_5mm_visible"), 0);
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_1cm_visible"), 1);
}

// Frames are averaged; an empty mesh is a frame that scores 0, and no frame writes nothing.
TEST(ScoreSum, AveragesFramesAndCountsAnEmptyMeshAsZero) {
  const Parallel pool(2);
  const TriangleMesh truth = Square(0);
  ScoreSum s;
  s.Add(truth, truth, truth, pool);
  s.Add(TriangleMesh{}, truth, truth, pool);
  BenchReport report("t");
  s.Report(report, "c", "s", "v");
  EXPECT_EQ(s.n, 2u);
  EXPECT_DOUBLE_EQ(Metric(report, "fscore_1cm"), 0.5);
  BenchReport none("t");
  ScoreSum{}.Report(none, "c", "s", "v");
  EXPECT_TRUE(none.results().empty());
}

}  // namespace
}  // namespace telemesh::harness
