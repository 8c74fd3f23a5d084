// The surface metrics agree with Open3D's computation on the same meshes and samples within 1 %.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "mesh_fixtures.hpp"
#include "support/test_data.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/io/ply.hpp"

namespace telemesh::eval {
namespace {

bool HaveOpen3d() {
  return std::system("/usr/bin/python3 -c 'import open3d' >/dev/null 2>&1") == 0;
}

std::string RunCommand(const std::string& cmd) {
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[4096];
    while (std::fgets(buf, sizeof buf, p)) out += buf;
    pclose(p);
  }
  return out;
}

// A sphere whose radius varies by +-8 mm with direction: distances to the plain sphere spread over
// 0-8 mm, so F-scores at 2, 4 and 6 mm are neither 0 nor 1.
TriangleMesh BumpySphere() {
  TriangleMesh m = testing::Sphere(0.5f, 96, 192);
  for (auto& p : m.positions) {
    const Eigen::Vector3f d = p.normalized();
    const float bump = 0.008f * std::sin(7.0f * d.x()) * std::cos(5.0f * d.y() + 3.0f * d.z());
    p = d * (0.5f + bump);
  }
  return m;
}

TEST(Open3dAgreement, SurfaceMetricsMatchOpen3dWithinOnePercent) {
  if (!HaveOpen3d()) GTEST_SKIP() << "python3-open3d not installed (scripts/setup installs it)";
  const TriangleMesh pred = BumpySphere();
  const TriangleMesh ref = testing::Sphere(0.5f, 64, 128);
  const PointCloud pred_s = SampleSurface(pred, 50000, 1);
  const PointCloud ref_s = SampleSurface(ref, 50000, 2);
  const Parallel pool(2);
  const std::vector<double> thresholds = {0.002, 0.004, 0.006};
  const SurfaceMetrics ours = MetricsFromDistances(
      DistancesToSurface(pred_s.positions, TriangleBvh(ref), pool),
      DistancesToSurface(ref_s.positions, TriangleBvh(pred), pool), thresholds);

  telemesh::testing::ScratchDir dir;
  PointCloud pred_points, ref_points;  // positions only
  pred_points.positions = pred_s.positions;
  ref_points.positions = ref_s.positions;
  ASSERT_TRUE(io::WritePly(dir.path() / "pred.ply", pred));
  ASSERT_TRUE(io::WritePly(dir.path() / "ref.ply", ref));
  ASSERT_TRUE(io::WritePly(dir.path() / "pred_s.ply", pred_points));
  ASSERT_TRUE(io::WritePly(dir.path() / "ref_s.ply", ref_points));
  const std::string script =
      std::string(std::getenv("TELEMESH_SOURCE_DIR")) + "/tests/eval/open3d_metrics.py";
  // (append, not operator+: GCC 12 reports a false -Wrestrict on string concatenation, bug 105329)
  std::string cmd = "/usr/bin/python3 ";  // Debian's Python, where python3-open3d lives
  cmd.append(script);
  for (const char* f : {"pred.ply", "ref.ply", "pred_s.ply", "ref_s.ply"})
    cmd.append(" ").append((dir.path() / f).string());
  for (double t : thresholds) cmd.append(" ").append(std::to_string(t));
  const auto theirs = nlohmann::json::parse(RunCommand(cmd.append(" 2>/dev/null")), nullptr, false);
  ASSERT_FALSE(theirs.is_discarded()) << "open3d_metrics.py printed no JSON";

  auto within_1pct = [](double a, double b) {
    return std::abs(a - b) <= 0.01 * std::max(std::abs(b), 1e-12);
  };
  EXPECT_TRUE(within_1pct(ours.accuracy_mean_m, theirs["accuracy_mean"].get<double>()))
      << ours.accuracy_mean_m << " vs " << theirs["accuracy_mean"];
  EXPECT_TRUE(within_1pct(ours.completeness_mean_m, theirs["completeness_mean"].get<double>()))
      << ours.completeness_mean_m << " vs " << theirs["completeness_mean"];
  EXPECT_TRUE(within_1pct(ours.chamfer_m, theirs["chamfer"].get<double>()));
  for (std::size_t i = 0; i < thresholds.size(); ++i) {
    const auto& s = theirs["scores"][i];
    EXPECT_TRUE(within_1pct(ours.scores[i].precision, s[1].get<double>())) << "t=" << thresholds[i];
    EXPECT_TRUE(within_1pct(ours.scores[i].recall, s[2].get<double>())) << "t=" << thresholds[i];
    EXPECT_TRUE(within_1pct(ours.scores[i].fscore, s[3].get<double>())) << "t=" << thresholds[i];
    // The case is informative: neither all nor nothing within the threshold.
    EXPECT_GT(ours.scores[i].fscore, 0.05);
    EXPECT_LT(ours.scores[i].fscore, 0.999);
  }
}

}  // namespace
}  // namespace telemesh::eval
