// Loop closure pieces on the simulated room (exact poses): TSDF de-integration undoes an
// integration, the loop detector finds the revisit when the camera comes round again (the room's
// path loops every 40 s) and none before, and ScanPipeline's trajectory stays within a centimetre.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "scan_env.hpp"
#include "telemesh/eval/trajectory_metrics.hpp"
#include "telemesh/pipeline/scan.hpp"
#include "telemesh/sim/room_scan.hpp"
#include "telemesh/tracking/loop_closure.hpp"

namespace telemesh::pipeline {
namespace {

using scan_env::LongRuns;
using scan_env::Opt;

std::unique_ptr<sim::RoomScan> Room(const Parallel& pool, double fps = 30.0, bool noise = true) {
  sim::RoomScanConfig c;
  c.noise = Opt("noise", noise ? 1 : 0) != 0;
  c.profile = scan_env::OptText("profile", c.profile);
  c.distortion = false;  // the pipeline takes undistorted pinhole frames
  c.fps = fps;
  auto scan = sim::RoomScan::Create(c, pool);
  EXPECT_TRUE(scan) << scan.error().ToString();
  return scan ? std::move(*scan) : nullptr;
}

TEST(ScanLoop, DeintegrationUndoesIntegration) {
  const Parallel pool(2);
  auto room = Room(pool);
  ASSERT_TRUE(room);
  const PinholeIntrinsics K = room->profile().depth_camera.intrinsics;
  fusion::TsdfConfig tc;
  tc.voxel_m = 0.02f;
  tc.truncation_m = 0.08f;
  tc.weighting = fusion::TsdfWeighting::kDepthNoise;
  tc.max_weight = 1e6f;  // no saturation: de-integration is exact
  fusion::TsdfVolume map(tc);
  RGBDFrame f[3];
  Transform3d T[3];
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(room->Render(i * 15, pool, f[i], T[i]));
  const auto input = [&](int i) {
    fusion::DepthFrameInput in;
    in.depth = &f[i].depth;
    in.intrinsics = K;
    in.T_world_cam = T[i];
    return in;
  };
  map.Integrate(input(0), pool);
  map.Integrate(input(1), pool);
  std::vector<fusion::TsdfBlock> before(map.num_blocks());
  for (std::size_t b = 0; b < map.num_blocks(); ++b) before[b] = map.block(b);
  map.Integrate(input(2), pool);
  const std::vector<fusion::BlockIndex> changed = map.Deintegrate(input(2), pool);
  EXPECT_GT(changed.size(), 100u);
  double worst_t = 0, worst_w = 0;
  std::size_t observed_new = 0;
  for (std::size_t b = 0; b < map.num_blocks(); ++b) {
    const fusion::TsdfBlock& now = map.block(b);
    const bool old = b < before.size();
    for (int v = 0; v < fusion::kBlockVoxels; ++v) {
      const auto k = static_cast<std::size_t>(v);
      const float w0 = old ? before[b].weight[k] : 0.0f;
      worst_w = std::max(worst_w, static_cast<double>(std::abs(now.weight[k] - w0)));
      if (w0 > 1e-3f)
        worst_t = std::max(worst_t, static_cast<double>(std::abs(now.tsdf[k] - before[b].tsdf[k])));
      if (!old && now.weight[k] > 0) ++observed_new;
    }
  }
  std::printf("de-integration: %zu blocks, worst tsdf difference %.2e, weight %.2e\n",
              changed.size(), worst_t, worst_w);
  EXPECT_LT(worst_t, 1e-4);
  EXPECT_LT(worst_w, 1e-3);
  EXPECT_EQ(observed_new, 0u);  // blocks only the third frame allocated are unobserved again
}

// Keyframes once a second round the room (exact renders), their poses drifting as odometry's
// would (yaw 0.1 deg/s, 2 mm/s): the detector must find the first keyframes again after one loop
// (40 s) and measure the revisit far better than the drift (4 deg and 9 cm by then), and find
// nothing in the first loop.
TEST(ScanLoop, DetectorFindsTheRevisitAndNothingElse) {
  const Parallel pool(2);
  auto room = Room(pool);
  ASSERT_TRUE(room);
  const PinholeIntrinsics K = room->profile().depth_camera.intrinsics;
  tracking::LoopClosureConfig lc;
  tracking::LoopDetector detector(lc, pool);
  std::vector<Transform3d> truth, drifted;
  RGBDFrame f;
  DepthImageM depth_m;
  int early_matches = 0, revisit_matches = 0;
  double worst_revisit_error = 0;
  for (int s = 0; s <= 46; ++s) {
    Transform3d T;
    ASSERT_TRUE(room->Render(s * 30, pool, f, T));
    truth.push_back(T);
    const Transform3d drift =
        Transform3d::FromAxisAngle(Eigen::Vector3d::UnitZ(), 0.1 * s * std::numbers::pi / 180.0,
                                   Eigen::Vector3d(0.002 * s, 0.001 * s, 0));
    drifted.push_back(drift * T);
    f.depth.ToMetres(depth_m);
    const int id = detector.Add(depth_m.view(), f.color.view(), K, drifted.back());
    tracking::TrackingInput in;
    in.depth_m = depth_m.view();
    in.color = f.color.view();
    in.intrinsics = K;
    const auto m = detector.Detect(id, in, drifted);
    const auto& st = detector.last_stats();
    if (st.near > 0)
      std::printf(
          "keyframe %d: %zu near, %zu similar (best %.2f), verification inliers %.2f rms %.1f mm "
          "%s\n",
          id, st.near, st.similar, st.best_similarity, st.best_track.inlier_ratio,
          st.best_track.rms_geometric_m * 1e3, st.best_track.message.c_str());
    if (!m) continue;
    const Transform3d T_true = truth[static_cast<std::size_t>(m->match)].Inverse() * T;
    const double err = TranslationDistance(T_true, m->T_match_query);
    std::printf("keyframe %d (t = %d s) matches %d: similarity %.2f, inliers %.2f, error %.1f mm\n",
                id, s, m->match, m->similarity, m->track.inlier_ratio, err * 1e3);
    if (s < 36) {
      ++early_matches;
    } else {
      ++revisit_matches;
      worst_revisit_error = std::max(worst_revisit_error, err);
    }
  }
  EXPECT_EQ(early_matches, 0);
  EXPECT_GE(revisit_matches, 3);
  // Measured: 6 revisits (t = 39-46 s), edge errors 6.7-22.5 mm on the D435's noisy depth.
  EXPECT_LT(worst_revisit_error, 0.03);
}

// ScanPipeline on the room: CI tracks 3 s of exact depth; TELEMESH_SCAN_LONG=1 one whole loop and
// the revisit with the D435's depth noise.
TEST(ScanLoop, RoomTrajectoryWithinOneCentimetre) {
  const Parallel pool(2);
  const double fps = Opt("fps", LongRuns() ? 15.0 : 30.0);
  auto room = Room(pool, fps, LongRuns());
  ASSERT_TRUE(room);
  const int frames = static_cast<int>(Opt("frames", LongRuns() ? 46 * fps : 90));
  ScanConfig config;
  config.mesh_every = 0;
  config.tsdf.max_depth_m = 6.0f;  // the room is larger than the 4 m default sees
  for (int l = 0; l < 3; ++l)
    config.tracking.max_pair_distance_m[static_cast<std::size_t>(l)] =
        static_cast<float>(Opt(("pd" + std::to_string(l)).c_str(),
                               config.tracking.max_pair_distance_m[static_cast<std::size_t>(l)]));
  config.tracking.min_inlier_ratio = Opt("minratio", config.tracking.min_inlier_ratio);
  config.tracking.max_rms_geometric_m = Opt("maxrms", config.tracking.max_rms_geometric_m);
  config.tracking.photometric_weight =
      static_cast<float>(Opt("pw", config.tracking.photometric_weight));
  config.tracking.depth_sigma_m = static_cast<float>(Opt("dsig", config.tracking.depth_sigma_m));
  config.tsdf.max_depth_m = static_cast<float>(Opt("maxdepth", config.tsdf.max_depth_m));
  config.tracking.max_depth_m = static_cast<float>(Opt("tmaxdepth", config.tracking.max_depth_m));
  config.raycast_downscale = static_cast<int>(Opt("ds", config.raycast_downscale));
  config.tsdf.voxel_m = static_cast<float>(Opt("voxel", config.tsdf.voxel_m));
  config.tsdf.truncation_m = static_cast<float>(Opt("trunc", config.tsdf.truncation_m));
  ScanPipeline scan(config, room->profile().depth_camera.intrinsics, pool);
  std::vector<eval::TimedPose> ref;
  RGBDFrame f;
  for (int i = 0; i < frames; ++i) {
    Transform3d T;
    ASSERT_TRUE(room->Render(i, pool, f, T));
    auto r = scan.Process(f.depth, f.color, i == 0 ? std::optional<Transform3d>(T) : std::nullopt);
    ASSERT_TRUE(r) << r.error().message;
    ref.push_back({i / fps, T});
    if (!r->fused && scan.lost_frames() <= 3)
      std::printf("frame %d lost: %s (inliers %zu, ratio %.2f, rms %.1f mm)\n", i,
                  r->track.message.c_str(), r->track.inliers, r->track.inlier_ratio,
                  r->track.rms_geometric_m * 1e3);
    if (r->loop_closed)
      std::printf("frame %d: loop closed, %zu frames re-integrated\n", i, r->reintegrated);
  }
  std::vector<eval::TimedPose> est;
  for (std::size_t i = 0; i < scan.trajectory().size(); ++i)
    est.push_back({static_cast<double>(i) / fps, scan.trajectory()[i]});
  eval::TrajectoryConfig tc;
  tc.alignment = eval::Alignment::kNone;  // the first pose is exact
  auto m = eval::CompareTrajectories(est, ref, tc);
  ASSERT_TRUE(m) << m.error().message;
  std::printf(
      "room, %d frames at %.0f fps: ATE RMSE %.2f mm (max %.2f), RPE %.2f mm, %zu lost, %zu "
      "loop closures\n",
      frames, fps, m->ate_rmse_m * 1e3, m->ate_max_m * 1e3, m->rpe_trans_rmse_m * 1e3,
      scan.lost_frames(), scan.loop_closures());
  EXPECT_EQ(scan.lost_frames(), 0u);
  EXPECT_LT(m->ate_rmse_m, 0.01);
}

}  // namespace
}  // namespace telemesh::pipeline
