// `bench scan --quick` without peers on the shared 7-Scenes frames and the simulated room: every
// case writes its metrics, and they are what a working scanner measures (a trajectory within
// centimetres of the reference, scores in [0, 1], positive times).
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/harness/suite.hpp"

namespace telemesh::harness {
namespace {

double Value(const BenchReport& report, const std::string& case_name, const std::string& metric,
             const std::string& variant = "") {
  const BenchRecord* r = report.Find(case_name, "telemesh", metric, variant);
  EXPECT_NE(r, nullptr) << case_name << " " << metric << " " << variant;
  return r != nullptr ? r->value : std::nan("");
}

TEST(ScanSuite, QuickRunWritesSaneMetricsForEveryCase) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  const Parallel pool(2);
  SuiteOptions options;
  options.quick = true;
  options.peers = false;
  options.data_dir = dir.parent_path().string();
  const SuiteContext ctx{.options = options, .pool = pool, .log = {}, .progress = {}};
  BenchReport report("scan");
  const Status st = RunScanSuite(ctx, report);
  ASSERT_TRUE(st) << st.error().message;

  for (const char* variant : {"2cm", "1cm"}) {
    const double ate = Value(report, "7scenes_track", "ate_rmse_m", variant);
    EXPECT_TRUE(std::isfinite(ate)) << variant;
    // Frame to model on the first 30 frames: about a centimetre (tests/pipeline); 5 cm is lost.
    EXPECT_LT(ate, 0.05) << variant;
    EXPECT_GE(ate, 0.0) << variant;
    EXPECT_LT(Value(report, "7scenes_track", "rpe_rot_deg", variant), 2.0) << variant;
    EXPECT_LE(Value(report, "7scenes_track", "lost_frames", variant), 4.0) << variant;
    EXPECT_GT(Value(report, "7scenes_track", "ms_per_frame", variant), 0.0) << variant;
    // Tracking plus integration costs more than tracking alone.
    EXPECT_GT(Value(report, "7scenes_track", "track_integrate_ms", variant),
              Value(report, "7scenes_track", "ms_per_frame", variant))
        << variant;
  }
  const double room_ate = Value(report, "room-kinect-v1_track", "ate_rmse_m", "2cm");
  EXPECT_TRUE(std::isfinite(room_ate));
  EXPECT_LT(room_ate, 0.05);
  EXPECT_GT(Value(report, "7scenes_integrate_1cm", "ms_per_frame"), 0.0);
  EXPECT_GT(Value(report, "7scenes_mesh_update_2cm", "mesh_ms"), 0.0);
  EXPECT_GE(Value(report, "7scenes_mesh_update_2cm", "mesh_ms_p90"),
            Value(report, "7scenes_mesh_update_2cm", "mesh_ms"));
  EXPECT_GT(Value(report, "7scenes_extract_1cm", "extract_ms"), 0.0);
  EXPECT_GT(Value(report, "7scenes_extract_1cm", "triangles"), 10000.0);

  for (const char* case_name :
       {"room_map_1cm", "room-kinect-v1_map_1cm", "room-kinect-v1_map_5mm"}) {
    for (const char* metric : {"fscore_1cm", "precision", "recall"}) {
      const double v = Value(report, case_name, metric);
      EXPECT_GE(v, 0.0) << case_name << " " << metric;
      EXPECT_LE(v, 1.0) << case_name << " " << metric;
    }
  }
  // Exact depth on true poses: the map is the room's surface (target 0.99 on the full run).
  EXPECT_GT(Value(report, "room_map_1cm", "fscore_1cm"), 0.9);
  // No peers: no Open3D records.
  for (const BenchRecord& r : report.results()) EXPECT_EQ(r.system, "telemesh") << r.case_name;
}

}  // namespace
}  // namespace telemesh::harness
