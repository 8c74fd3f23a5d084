#include "telemesh/harness/report.hpp"

#include <gtest/gtest.h>

#include <set>
#include <string>

namespace telemesh::harness {
namespace {

TEST(Summarize, MedianAndP90InterpolateBetweenSortedSamples) {
  const SampleStats s = Summarize({5, 1, 3, 2, 4});
  EXPECT_EQ(s.n, 5u);
  EXPECT_DOUBLE_EQ(s.median, 3);
  EXPECT_DOUBLE_EQ(s.p90, 4.6);  // position 0.9 * 4 = 3.6 between 4 and 5
  EXPECT_DOUBLE_EQ(s.mean, 3);
  EXPECT_DOUBLE_EQ(s.min, 1);
  EXPECT_DOUBLE_EQ(s.max, 5);
  EXPECT_DOUBLE_EQ(Summarize({1, 2, 3, 10}).median, 2.5);
  EXPECT_DOUBLE_EQ(Summarize({7}).p90, 7);
  const SampleStats none = Summarize({});
  EXPECT_EQ(none.n, 0u);
  EXPECT_EQ(none.median, 0);
}

TEST(BenchReport, FrameTimesAreMedianP90AndFpsOfTheMedian) {
  BenchReport report("t");
  report.AddFrameTimes("c", "telemesh", {30, 10, 20}, "v");
  ASSERT_NE(report.Find("c", "telemesh", "ms_per_frame", "v"), nullptr);
  EXPECT_DOUBLE_EQ(report.Find("c", "telemesh", "ms_per_frame", "v")->value, 20);
  EXPECT_DOUBLE_EQ(report.Find("c", "telemesh", "ms_per_frame_p90", "v")->value, 28);
  EXPECT_DOUBLE_EQ(report.Find("c", "telemesh", "fps", "v")->value, 50);
  EXPECT_EQ(report.Find("c", "telemesh", "fps", ""), nullptr);
}

TEST(BenchReport, SpeedRatiosAreAgainstThePeersFastestVariantThatHasTheMetric) {
  BenchReport report("t");
  report.Add("a", "telemesh", "fuse_mesh_ms", 2, "ms", "tsdf");
  report.Add("a", "telemesh", "fuse_mesh_ms", 4, "ms", "occupancy");  // not asked for
  report.Add("a", "open3d", "fuse_mesh_ms", 20, "ms", "legacy");
  report.Add("a", "open3d", "fuse_mesh_ms", 10, "ms", "vbg");
  report.Add("a", "open3d", "fscore_1cm", 0.9, "", "vbg-failed");       // no time: not a candidate
  report.Add("a", "open3d", "fuse_mesh_ms", 0, "ms", "empty");          // not positive
  report.Add({"a", "open3d", "fuse_mesh_ms", 1, "ms", true, "paper"});  // published
  report.Add("b", "telemesh", "fuse_mesh_ms", 3, "ms", "tsdf");         // no peer on b
  report.Add("a", "pcl", "fuse_mesh_ms", 1, "ms", "other peer");

  const auto written = report.AddSpeedRatios("telemesh", "open3d", "fuse_mesh_ms", "", {"tsdf"});
  ASSERT_EQ(written.size(), 1u);
  EXPECT_EQ(written[0].case_name, "a");
  EXPECT_EQ(written[0].variant, "tsdf");
  EXPECT_EQ(written[0].against_variant, "vbg");
  EXPECT_DOUBLE_EQ(written[0].ratio, 5);
  const BenchRecord* r = report.Find("a", "telemesh", "ratio_vs_open3d", "tsdf");
  ASSERT_NE(r, nullptr);
  EXPECT_DOUBLE_EQ(r->value, 5);
  EXPECT_EQ(r->unit, "x");
  EXPECT_EQ(report.Find("a", "telemesh", "ratio_vs_open3d", "occupancy"), nullptr);
  EXPECT_EQ(report.Find("b", "telemesh", "ratio_vs_open3d", "tsdf"), nullptr);

  // Without variants: only the rows that have none (bench fusion's), with the suffix.
  report.Add("a", "telemesh", "extract_ms", 1, "ms");
  report.Add("a", "open3d", "extract_ms", 3, "ms", "legacy");
  report.Add("a", "open3d", "extract_ms", 4, "ms", "vbg");
  const auto plain = report.AddSpeedRatios("telemesh", "open3d", "extract_ms", "_extract");
  ASSERT_EQ(plain.size(), 1u);
  EXPECT_EQ(plain[0].against_variant, "legacy");
  ASSERT_NE(report.Find("a", "telemesh", "ratio_vs_open3d_extract"), nullptr);
  EXPECT_DOUBLE_EQ(report.Find("a", "telemesh", "ratio_vs_open3d_extract")->value, 3);
}

std::set<std::string> Keys(const nlohmann::json& j) {
  std::set<std::string> keys;
  for (const auto& [k, v] : j.items()) keys.insert(k);
  return keys;
}

TEST(BenchReport, JsonFollowsTheContract) {
  BenchReport report("telepresence");
  report.input()["studio"] = "s";
  report.config()["quick"] = true;
  report.Add("studio/10mm", "telemesh", "ms_per_frame", 4.5, "ms");
  report.Add({"seed-000-table-1", "seed-000", "fps", 78, "fps", true, "hoppe"});
  report.Add("studio/10mm", "open3d", "fuse_mesh_ms", 40, "ms", "VoxelBlockGrid");
  const nlohmann::json machine =
      MachineInfo(2, {.version = "1.2.3", .git = "abc123", .build_type = "Release"});
  const nlohmann::json j = report.ToJson(machine);

  EXPECT_EQ(Keys(j), (std::set<std::string>{"suite", "machine", "input", "config", "results"}));
  EXPECT_EQ(j["suite"], "telepresence");
  EXPECT_EQ(Keys(j["machine"]),
            (std::set<std::string>{"cpu", "cores", "threads", "os", "build", "version", "git"}));
  EXPECT_EQ(j["machine"]["threads"], 2);
  EXPECT_EQ(j["machine"]["version"], "1.2.3");
  EXPECT_EQ(j["machine"]["git"], "abc123");
  EXPECT_EQ(j["machine"]["build"], "Release");
  EXPECT_EQ(j["input"]["studio"], "s");
  EXPECT_EQ(j["config"]["quick"], true);
  ASSERT_EQ(j["results"].size(), 3u);
  const std::set<std::string> base = {"case", "system", "metric", "value", "unit"};
  EXPECT_EQ(Keys(j["results"][0]), base);  // no variant, not published: neither key
  EXPECT_EQ(j["results"][0]["case"], "studio/10mm");
  EXPECT_EQ(j["results"][0]["value"], 4.5);
  std::set<std::string> published = base;
  published.insert({"published", "variant"});
  EXPECT_EQ(Keys(j["results"][1]), published);
  EXPECT_EQ(j["results"][1]["published"], true);
  EXPECT_EQ(j["results"][1]["variant"], "hoppe");
  std::set<std::string> variant = base;
  variant.insert("variant");
  EXPECT_EQ(Keys(j["results"][2]), variant);
  EXPECT_EQ(j["results"][2]["variant"], "VoxelBlockGrid");

  const std::string table = report.Table();
  EXPECT_NE(table.find("(published)"), std::string::npos);
  EXPECT_NE(table.find("VoxelBlockGrid"), std::string::npos);
}

TEST(RunCapture, ReturnsStdoutAndRefusesAFailedCommand) {
  EXPECT_EQ(RunCapture("printf 'a b\\nc'"), std::optional<std::string>("a b\nc"));
  EXPECT_EQ(RunCapture("printf partial; exit 3"), std::nullopt);
}

}  // namespace
}  // namespace telemesh::harness
