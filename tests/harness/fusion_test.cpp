// The fusion suite's helpers that need no data: the frame list the Open3D peer reads, and the
// scoring of a fused mesh against FusionReference surfaces.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "eval/mesh_fixtures.hpp"

#include "telemesh/harness/internal/fusion.hpp"

namespace telemesh::harness {
namespace {

namespace fs = std::filesystem;

TEST(FusionFrameList, OneLineOfPathAndExactRowMajorPosePerFrame) {
  FusionFrames frames;
  frames.depth.resize(2);
  frames.depth_paths = {"/data/frame-000000.depth.png", "/data/frame-000007.depth.png"};
  frames.T_world_cam = {
      Transform3d::FromAxisAngle({0.3, -1.0, 0.7}, 0.9, {1.0 / 3.0, -2.5, 0.125}),
      Transform3d::FromAxisAngle({1.0, 0.0, 0.0}, 1e-7, {1e-12, 4.0 / 7.0, -3.0})};
  const fs::path path = fs::temp_directory_path() / "telemesh-fusion-test-frames.txt";
  ASSERT_TRUE(WriteFusionFrameList(frames, path));

  std::ifstream in(path);
  std::string line;
  for (std::size_t i = 0; i < frames.depth.size(); ++i) {
    ASSERT_TRUE(std::getline(in, line)) << i;
    std::istringstream fields(line);
    std::string depth_path;
    fields >> depth_path;
    EXPECT_EQ(depth_path, frames.depth_paths[i]);
    const Eigen::Matrix4d T = frames.T_world_cam[i].ToMatrix();
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) {
        double v = 0;
        ASSERT_TRUE(fields >> v) << i << " " << r << " " << c;
        EXPECT_EQ(v, T(r, c)) << i << " " << r << " " << c;  // 17 digits: the double itself
      }
    }
    std::string rest;
    EXPECT_FALSE(fields >> rest) << rest;
  }
  EXPECT_FALSE(std::getline(in, line));
  fs::remove(path);
}

TEST(FusionFrameList, AnUnwritablePathIsAnIoErrorNamingIt) {
  FusionFrames frames;
  frames.depth.resize(1);
  frames.depth_paths = {"d.png"};
  frames.T_world_cam = {Transform3d::Identity()};
  const fs::path path = fs::temp_directory_path() / "telemesh-no-such-dir" / "frames.txt";
  const Status st = WriteFusionFrameList(frames, path);
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, ErrorCode::kIo);
  EXPECT_EQ(st.error().message, path.string() + ": cannot write");
}

// A 1 m square at height z, 20 x 20 quads; `half` keeps only the quads with x <= 0.5.
TriangleMesh Square(float z, bool half = false) {
  TriangleMesh m = eval::testing::Square(1.0f, 20, z);
  if (half) {
    std::erase_if(m.triangles, [&m](const Triangle& t) { return m.positions[t[1]].x() > 0.5f; });
  }
  return m;
}

double Metric(const BenchReport& report, const std::string& system, const std::string& metric) {
  const BenchRecord* r = report.Find("c", system, metric, "v");
  EXPECT_NE(r, nullptr) << system << " " << metric;
  return r != nullptr ? r->value : -1;
}

TEST(FusionAccuracy, ItselfScoresPerfectlyAndAShiftedCopyByItsOffset) {
  const Parallel pool(2);
  const TriangleMesh truth = Square(0);
  const FusionReference refs[] = {{&truth, &truth, ""}};
  BenchReport report("fusion");
  AddFusionAccuracy(report, "c", "same", "v", truth, refs, 20000, pool);
  EXPECT_DOUBLE_EQ(Metric(report, "same", "fscore_5mm"), 1);
  EXPECT_DOUBLE_EQ(Metric(report, "same", "fscore_1cm"), 1);
  EXPECT_NEAR(Metric(report, "same", "chamfer_mm"), 0, 1e-3);
  EXPECT_NEAR(Metric(report, "same", "accuracy_mm"), 0, 1e-3);
  EXPECT_NEAR(Metric(report, "same", "completeness_mm"), 0, 1e-3);

  // 3 mm above: every distance is 3 mm, inside 5 mm; 7 mm above: outside 5 mm, inside 1 cm.
  AddFusionAccuracy(report, "c", "up3mm", "v", Square(0.003f), refs, 20000, pool);
  EXPECT_NEAR(Metric(report, "up3mm", "accuracy_mm"), 3, 1e-3);
  EXPECT_NEAR(Metric(report, "up3mm", "completeness_mm"), 3, 1e-3);
  EXPECT_NEAR(Metric(report, "up3mm", "chamfer_mm"), 3, 1e-3);
  EXPECT_DOUBLE_EQ(Metric(report, "up3mm", "fscore_5mm"), 1);
  AddFusionAccuracy(report, "c", "up7mm", "v", Square(0.007f), refs, 20000, pool);
  EXPECT_NEAR(Metric(report, "up7mm", "accuracy_mm"), 7, 1e-3);
  EXPECT_DOUBLE_EQ(Metric(report, "up7mm", "fscore_5mm"), 0);
  EXPECT_DOUBLE_EQ(Metric(report, "up7mm", "fscore_1cm"), 1);
  EXPECT_EQ(report.results().size(), 15u);
}

TEST(FusionAccuracy, CompletenessIsToTheSeenPartAndNamesCarryTheSuffix) {
  const Parallel pool(2);
  const TriangleMesh truth = Square(0), seen = Square(0, true);
  const FusionReference refs[] = {{&truth, &truth, ""}, {&truth, &seen, "_seen"}};
  BenchReport report("fusion");
  // Only the seen half reconstructed: complete against the seen part, not against the whole.
  AddFusionAccuracy(report, "c", "s", "v", seen, refs, 20000, pool);
  EXPECT_NEAR(Metric(report, "s", "accuracy_mm"), 0, 1e-3);
  EXPECT_NEAR(Metric(report, "s", "accuracy_mm_seen"), 0, 1e-3);
  EXPECT_NEAR(Metric(report, "s", "completeness_mm_seen"), 0, 1e-3);
  // The unseen half lies 0..0.5 m from the prediction's edge: 125 mm on average.
  EXPECT_NEAR(Metric(report, "s", "completeness_mm"), 125, 5);
  EXPECT_DOUBLE_EQ(Metric(report, "s", "fscore_1cm_seen"), 1);
  // Precision 1, recall 0.51 (the seen half and the 1 cm beside it): F = 2 * 0.51 / 1.51.
  EXPECT_NEAR(Metric(report, "s", "fscore_1cm"), 2 * 0.51 / 1.51, 0.02);
  EXPECT_EQ(report.results().size(), 10u);

  BenchReport empty("fusion");
  AddFusionAccuracy(empty, "c", "s", "v", TriangleMesh{}, refs, 20000, pool);
  EXPECT_TRUE(empty.results().empty());
}

}  // namespace
}  // namespace telemesh::harness
