// Frame-to-frame tracking on real Kinect v1 data (7-Scenes redkitchen, frames 0-99) against the
// dataset's reference poses: ATE after a rigid alignment, and the time per frame.
#include <chrono>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/eval/trajectory_metrics.hpp"
#include "telemesh/io/datasets.hpp"
#include "telemesh/tracking/rgbd_tracker.hpp"

namespace telemesh::tracking {
namespace {

struct Loaded {
  std::vector<DepthImageM> depth;
  std::vector<ColorImage> color;
  std::vector<Transform3d> T_world_cam_ref;
  PinholeIntrinsics K;
};

struct RunFigures {
  eval::TrajectoryMetrics metrics;
  double track_ms = 0, model_ms = 0;
  int lost = 0;
};

RunFigures RunFrameToFrame(const Loaded& d, const TrackingConfig& cfg, bool use_color) {
  const Parallel pool(2);
  RgbdTracker tracker(cfg, pool);
  ModelView model;
  std::vector<eval::TimedPose> est, ref;
  Transform3d T = d.T_world_cam_ref[0];  // start at the reference pose
  RunFigures fig;
  double track_s = 0, model_s = 0;
  using Clock = std::chrono::steady_clock;
  const ColorImage none;
  for (std::size_t i = 0; i < d.depth.size(); ++i) {
    if (i > 0) {
      TrackingInput in;
      in.depth_m = d.depth[i].view();
      if (use_color) in.color = d.color[i].view();
      in.intrinsics = d.K;
      const auto t0 = Clock::now();
      const TrackResult r = tracker.Track(in, model, T);
      track_s += std::chrono::duration<double>(Clock::now() - t0).count();
      if (r.ok)
        T = r.T_world_cam;  // a lost frame keeps the previous pose
      else
        ++fig.lost;
    }
    est.push_back({static_cast<double>(i) / 30.0, T});
    ref.push_back({static_cast<double>(i) / 30.0, d.T_world_cam_ref[i]});
    const auto t0 = Clock::now();
    ModelViewFromFrame(d.depth[i].view(), (use_color ? d.color[i] : none).view(), d.K, T, pool,
                       model);
    model_s += std::chrono::duration<double>(Clock::now() - t0).count();
  }
  auto m = eval::CompareTrajectories(est, ref);
  EXPECT_TRUE(m) << m.error().message;
  if (m) fig.metrics = *m;
  const auto n = static_cast<double>(d.depth.size() - 1);
  fig.track_ms = 1e3 * track_s / n;
  fig.model_ms = 1e3 * model_s / n;
  return fig;
}

TEST(SevenScenesTracking, FrameToFrameAteOnFrames0To99) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  auto src = io::OpenSource(dir);
  ASSERT_TRUE(src) << src.error().message;
  auto* indexed = dynamic_cast<io::IndexedSource*>(src->get());
  ASSERT_NE(indexed, nullptr);
  const SensorCalibration& sensor = (*src)->rig().sensors[0];
  Loaded d;
  d.K = sensor.depth_camera.intrinsics;
  FrameSet fs;
  for (std::size_t i = 0; i < 100; ++i) {
    ASSERT_TRUE(indexed->Read(i, fs)) << i;
    ASSERT_TRUE(fs.T_world_rig_gt.has_value());
    DepthImageM z;
    fs.frames[0].depth.ToMetres(z);
    d.depth.push_back(std::move(z));
    d.color.push_back(fs.frames[0].color);
    d.T_world_cam_ref.push_back(*fs.T_world_rig_gt * sensor.T_rig_depth);
  }
  ASSERT_EQ(d.color[0].width(), d.K.width);

  const TrackingConfig hybrid;
  TrackingConfig geometric;
  geometric.photometric_weight = 0;
  const RunFigures h = RunFrameToFrame(d, hybrid, true);
  const RunFigures g = RunFrameToFrame(d, geometric, false);
  for (const auto& [name, f] : {std::pair{"hybrid", h}, std::pair{"geometric", g}}) {
    std::printf(
        "7-Scenes redkitchen 0-99 frame to frame, %s: ATE RMSE %.2f mm (max %.2f mm), RPE %.2f "
        "mm / %.3f deg, lost %d; %.2f ms per frame tracking + %.2f ms model view (2 threads)\n",
        name, f.metrics.ate_rmse_m * 1e3, f.metrics.ate_max_m * 1e3,
        f.metrics.rpe_trans_rmse_m * 1e3, f.metrics.rpe_rot_rmse_deg, f.lost, f.track_ms,
        f.model_ms);
  }
  ::testing::Test::RecordProperty("ate_rmse_mm_hybrid", std::to_string(h.metrics.ate_rmse_m * 1e3));
  ::testing::Test::RecordProperty("ms_per_frame_hybrid", std::to_string(h.track_ms));
  EXPECT_EQ(h.lost, 0);
  EXPECT_LT(h.metrics.ate_rmse_m, 0.02);
  EXPECT_LT(g.metrics.ate_rmse_m, 0.02);
}

}  // namespace
}  // namespace telemesh::tracking
