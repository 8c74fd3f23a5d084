// Long scans: ScanPipeline tracking frame to model over 7-Scenes redkitchen (real Kinect v1) and
// the simulated `room` (exact poses), measured against the reference trajectories: ATE (rigidly
// aligned, as eval does by default, and unaligned from the shared first pose), RPE, lost frames,
// and milliseconds per frame for raycast, tracking and integration. CI runs short slices; set
// TELEMESH_SCAN_LONG=1 for 7-Scenes frames 0-499 at 2 cm and 1 cm and one whole room loop.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "scan_env.hpp"
#include "support/test_data.hpp"
#include "telemesh/core/process_cpu.hpp"
#include "telemesh/eval/trajectory_metrics.hpp"
#include "telemesh/io/datasets.hpp"
#include "telemesh/pipeline/scan.hpp"
#include "telemesh/sim/room_scan.hpp"

namespace telemesh::pipeline {
namespace {

using scan_env::LongRuns;
using scan_env::Opt;

ScanConfig WithOverrides(ScanConfig c) {
  c.tracking.photometric_weight = static_cast<float>(Opt("pw", c.tracking.photometric_weight));
  c.tracking.intensity_sigma = static_cast<float>(Opt("isig", c.tracking.intensity_sigma));
  c.tracking.depth_sigma_m = static_cast<float>(Opt("dsig", c.tracking.depth_sigma_m));
  c.tracking.finest_stride = static_cast<int>(Opt("stride", c.tracking.finest_stride));
  c.tracking.iterations[0] = static_cast<int>(Opt("it0", c.tracking.iterations[0]));
  c.tracking.iterations[1] = static_cast<int>(Opt("it1", c.tracking.iterations[1]));
  c.tracking.iterations[2] = static_cast<int>(Opt("it2", c.tracking.iterations[2]));
  c.tracking.max_pair_distance_m[0] =
      static_cast<float>(Opt("pd0", c.tracking.max_pair_distance_m[0]));
  c.tracking.kernel_threshold = static_cast<float>(Opt("kt", c.tracking.kernel_threshold));
  if (Opt("tukey", 0) != 0) c.tracking.kernel = registration::RobustKernel::kTukey;
  c.raycast_downscale = static_cast<int>(Opt("ds", c.raycast_downscale));
  c.constant_velocity = Opt("cv", c.constant_velocity ? 1 : 0) != 0;
  c.previous_frame_intensity = Opt("pfi", c.previous_frame_intensity ? 1 : 0) != 0;
  c.tsdf.max_weight = static_cast<float>(Opt("maxw", c.tsdf.max_weight));
  return c;
}

struct ScanFigures {
  eval::TrajectoryMetrics aligned, unaligned;
  std::size_t frames = 0, lost = 0, relocalised = 0, loops = 0;
  double raycast_ms = 0, track_ms = 0, integrate_ms = 0, loop_ms = 0, cpu_ms = 0;
  int worst_frame = -1;
  double worst_error_m = 0;
};

// Feeds frames [0, n) from `next` (depth, colour, reference pose of frame i) into a ScanPipeline
// and compares its trajectory with the reference.
template <typename Next>
ScanFigures RunScan(const ScanConfig& config, const PinholeIntrinsics& K, std::size_t n, double fps,
                    Next&& next, const char* name) {
  const Parallel pool(2);
  ScanPipeline scan(config, K, pool);
  std::vector<eval::TimedPose> ref;
  ScanFigures f;
  DepthImage depth;
  ColorImage color;
  Transform3d T_ref;
  for (std::size_t i = 0; i < n; ++i) {
    if (!next(i, depth, color, T_ref)) {
      ADD_FAILURE() << name << ": frame " << i << " could not be read";
      return f;
    }
    const double c0 = ProcessCpuMs();
    auto r = scan.Process(depth, color, i == 0 ? std::optional<Transform3d>(T_ref) : std::nullopt);
    f.cpu_ms += ProcessCpuMs() - c0;
    if (!r) {
      ADD_FAILURE() << r.error().message;
      return f;
    }
    ref.push_back({static_cast<double>(i) / fps, T_ref});
    f.raycast_ms += r->raycast_ms;
    f.track_ms += r->track_ms;
    f.integrate_ms += r->integrate_ms;
    f.loop_ms += r->loop_ms;
    f.relocalised += r->relocalised ? 1 : 0;
    if (getenv("TELEMESH_SCAN_TRACE") != nullptr) {
      const Transform3d& T = r->T_world_cam;
      std::printf("%zu err %.1f mm inl %.3f rms %.2f mm it %d %s%s\n", i,
                  TranslationDistance(T, T_ref) * 1e3, r->track.inlier_ratio,
                  r->track.rms_geometric_m * 1e3, r->track.iterations, r->track.message.c_str(),
                  r->loop_closed ? " LOOP" : "");
    }
  }
  // Frames fused after a loop closure were corrected: compare the final (optimised) trajectory.
  const std::vector<Transform3d>& traj = scan.trajectory();
  std::vector<eval::TimedPose> est;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    est.push_back({static_cast<double>(i) / fps, traj[i]});
    const double e = TranslationDistance(traj[i], ref[i].T_world_cam);
    if (e > f.worst_error_m) {
      f.worst_error_m = e;
      f.worst_frame = static_cast<int>(i);
    }
  }
  f.frames = n;
  f.lost = scan.lost_frames();
  f.loops = scan.loop_closures();
  auto a = eval::CompareTrajectories(est, ref);
  eval::TrajectoryConfig none;
  none.alignment = eval::Alignment::kNone;
  auto u = eval::CompareTrajectories(est, ref, none);
  EXPECT_TRUE(a && u);
  if (a) f.aligned = *a;
  if (u) f.unaligned = *u;
  const auto d = static_cast<double>(std::max<std::size_t>(1, n - 1));
  std::printf(
      "%s, %zu frames at %.0f mm: ATE RMSE %.2f mm aligned (%.2f unaligned, max %.2f at frame %d), "
      "RPE %.2f mm / %.3f deg, %zu lost, %zu relocalised, %zu loop closures; per frame: raycast "
      "%.2f ms, track %.2f ms, integrate %.2f ms, loop closure %.2f ms (wall); %.2f ms CPU (both "
      "threads)\n",
      name, n, config.tsdf.voxel_m * 1e3, f.aligned.ate_rmse_m * 1e3, f.unaligned.ate_rmse_m * 1e3,
      f.worst_error_m * 1e3, f.worst_frame, f.aligned.rpe_trans_rmse_m * 1e3,
      f.aligned.rpe_rot_rmse_deg, f.lost, f.relocalised, f.loops, f.raycast_ms / d, f.track_ms / d,
      f.integrate_ms / d, f.loop_ms / d, f.cpu_ms / d);
  return f;
}

ScanFigures RunSevenScenes(const std::filesystem::path& dir, std::size_t n, float voxel_m,
                           const ScanConfig& base = {}) {
  auto src = io::OpenSource(dir);
  EXPECT_TRUE(src) << src.error().message;
  if (!src) return {};
  auto* indexed = dynamic_cast<io::IndexedSource*>(src->get());
  EXPECT_NE(indexed, nullptr);
  if (indexed == nullptr) return {};
  const SensorCalibration& sensor = (*src)->rig().sensors[0];
  ScanConfig config = WithOverrides(base);
  voxel_m = static_cast<float>(Opt("voxel", voxel_m));
  n = static_cast<std::size_t>(Opt("n", static_cast<double>(n)));
  config.tsdf.voxel_m = voxel_m;
  config.tsdf.truncation_m = 4 * voxel_m;
  config.mesh_every = 0;  // tracking and integration only
  FrameSet fs;
  return RunScan(
      config, sensor.depth_camera.intrinsics, n, 30.0,
      [&](std::size_t i, DepthImage& depth, ColorImage& color, Transform3d& T) {
        if (!indexed->Read(i, fs) || !fs.T_world_rig_gt) return false;
        depth = fs.frames[0].depth;
        color = fs.frames[0].color;
        T = *fs.T_world_rig_gt * sensor.T_rig_depth;
        return true;
      },
      "7-Scenes redkitchen");
}

// 7-Scenes frames 0-149 in CI (through the fast turn near frame 122); 0-499 at 2 cm and 1 cm with
// TELEMESH_SCAN_LONG=1.
TEST(ScanLong, SevenScenesRedkitchen) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  if (!LongRuns()) {
    const ScanFigures f = RunSevenScenes(dir, 150, 0.02f);
    EXPECT_EQ(f.lost, 0u);
    EXPECT_LT(f.aligned.ate_rmse_m, 0.02);
    return;
  }
  const ScanFigures f2 = RunSevenScenes(dir, 500, 0.02f);
  const ScanFigures f1 = RunSevenScenes(dir, 500, 0.01f);
  // Measured 28.3 mm at 2 cm. The reference poses jump where the images do not move (frame 122:
  // 36 mm in one frame where Open3D's and this odometry see 7 mm; frames 448-453 likewise), and
  // those jumps are most of the error.
  EXPECT_EQ(f2.lost, 0u);
  EXPECT_EQ(f1.lost, 0u);
  EXPECT_LT(f2.aligned.ate_rmse_m, 0.035);
  EXPECT_LT(f1.aligned.ate_rmse_m, 0.035);
}

}  // namespace
}  // namespace telemesh::pipeline
