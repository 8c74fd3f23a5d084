// Frame-to-frame tracking on real Kinect v1 data (7-Scenes redkitchen, frames 0-99) against the
// dataset's reference poses: ATE after a rigid alignment, and the time per frame.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/core/process_cpu.hpp"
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
  double track_ms = 0, model_ms = 0, track_cpu_ms = 0;
  int lost = 0;
  int iterations = 0;
};

RunFigures RunFrameToFrame(const Loaded& d, const TrackingConfig& cfg, bool use_color) {
  const Parallel pool(2);
  RgbdTracker tracker(cfg, pool);
  ModelView model;
  std::vector<eval::TimedPose> est, ref;
  Transform3d T = d.T_world_cam_ref[0];  // start at the reference pose
  RunFigures fig;
  double track_s = 0, model_s = 0, track_cpu_ms = 0;
  using Clock = std::chrono::steady_clock;
  const ColorImage none;
  for (std::size_t i = 0; i < d.depth.size(); ++i) {
    if (i > 0) {
      TrackingInput in;
      in.depth_m = d.depth[i].view();
      if (use_color) in.color = d.color[i].view();
      in.intrinsics = d.K;
      const auto t0 = Clock::now();
      const double c0 = ProcessCpuMs();
      const TrackResult r = tracker.Track(in, model, T);
      track_cpu_ms += ProcessCpuMs() - c0;
      fig.iterations += r.iterations;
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
  double le = 0, lr = 0;
  for (std::size_t i = 1; i < est.size(); ++i) {
    le += TranslationDistance(est[i - 1].T_world_cam, est[i].T_world_cam);
    lr += TranslationDistance(ref[i - 1].T_world_cam, ref[i].T_world_cam);
  }
  std::printf("path %.1f mm estimated, %.1f mm reference, %.1f iterations per frame\n", le * 1e3,
              lr * 1e3, fig.iterations / static_cast<double>(d.depth.size() - 1));
  auto m = eval::CompareTrajectories(est, ref);
  EXPECT_TRUE(m) << m.error().message;
  if (m) fig.metrics = *m;
  const auto n = static_cast<double>(d.depth.size() - 1);
  fig.track_ms = 1e3 * track_s / n;
  fig.model_ms = 1e3 * model_s / n;
  fig.track_cpu_ms = track_cpu_ms / n;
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
  TrackingConfig geometric = hybrid;
  geometric.photometric_weight = 0;
  const RunFigures h = RunFrameToFrame(d, hybrid, true);
  const RunFigures g = RunFrameToFrame(d, geometric, false);
  for (const auto& [name, f] : {std::pair{"hybrid", h}, std::pair{"geometric", g}}) {
    std::printf(
        "7-Scenes redkitchen 0-99 frame to frame, %s: ATE RMSE %.2f mm (max %.2f mm), RPE %.2f "
        "mm / %.3f deg, lost %d; per frame: tracking %.2f ms wall (%.2f ms CPU, both threads) + "
        "%.2f ms "
        "model view\n",
        name, f.metrics.ate_rmse_m * 1e3, f.metrics.ate_max_m * 1e3,
        f.metrics.rpe_trans_rmse_m * 1e3, f.metrics.rpe_rot_rmse_deg, f.lost, f.track_ms,
        f.track_cpu_ms, f.model_ms);
  }
  ::testing::Test::RecordProperty("ate_rmse_mm_hybrid", std::to_string(h.metrics.ate_rmse_m * 1e3));
  // Measured here: 8.8 mm (hybrid) and 9.6 mm (geometry only) over the first 0.59 m of the path.
  // The bound leaves 1.5x for other compilers and thread counts while failing the defects seen
  // while building this (no depth-noise weights: 20-24 mm; the pose rotations fed back
  // unorthonormalized: 90 mm and lost frames). For scale, Open3D's hybrid RGB-D odometry gets about
  // 23 mm frame to frame over frames 0-499 (3.98 m). Speed is measured by the benchmark, not here.
  EXPECT_EQ(h.lost, 0);
  EXPECT_EQ(g.lost, 0);
  EXPECT_LT(h.metrics.ate_rmse_m, 0.015);
  EXPECT_LT(g.metrics.ate_rmse_m, 0.015);
  EXPECT_LT(h.metrics.rpe_rot_rmse_deg, 0.15);
}

}  // namespace
}  // namespace telemesh::tracking
