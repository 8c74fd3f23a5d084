// The scan loop on real Kinect frames (7-Scenes redkitchen, reference poses): frame-to-model
// tracking against the map's raycast stays on the reference path, and the block mesh store it
// keeps is the map's mesh.
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/eval/trajectory_metrics.hpp"
#include "telemesh/io/datasets.hpp"
#include "telemesh/meshing/marching_cubes.hpp"
#include "telemesh/pipeline/scan.hpp"

namespace telemesh::pipeline {
namespace {

constexpr std::size_t kFrames = 60;

struct Sequence {
  PinholeIntrinsics K;
  std::vector<DepthImage> depth;
  std::vector<ColorImage> color;
  std::vector<Transform3d> T_world_cam;
};

bool Load(const std::string& dir, Sequence& s) {
  auto src = io::OpenSource(dir);
  if (!src) return false;
  auto* indexed = dynamic_cast<io::IndexedSource*>(src->get());
  if (!indexed) return false;
  const SensorCalibration& sensor = (*src)->rig().sensors[0];
  s.K = sensor.depth_camera.intrinsics;
  FrameSet fs;
  for (std::size_t i = 0; i < kFrames; ++i) {
    if (!indexed->Read(i, fs) || !fs.T_world_rig_gt) return false;
    s.depth.push_back(fs.frames[0].depth);
    s.color.push_back(fs.frames[0].color);
    s.T_world_cam.push_back(*fs.T_world_rig_gt * sensor.T_rig_depth);
  }
  return true;
}

TEST(ScanPipeline, FrameToModelTrackingFollowsTheReferencePath) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  Sequence s;
  ASSERT_TRUE(Load(dir.string(), s));
  const Parallel pool(2);
  ScanConfig config;
  ScanPipeline scan(config, s.K, pool);
  std::vector<eval::TimedPose> est, ref;
  for (std::size_t i = 0; i < kFrames; ++i) {
    auto r = scan.Process(s.depth[i], s.color[i],
                          i == 0 ? std::optional<Transform3d>(s.T_world_cam[0]) : std::nullopt);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_TRUE(r->fused) << "frame " << i << ": " << r->track.message;
    est.push_back({static_cast<double>(i) / 30.0, r->T_world_cam});
    ref.push_back({static_cast<double>(i) / 30.0, s.T_world_cam[i]});
  }
  eval::TrajectoryConfig tc;
  tc.alignment = eval::Alignment::kNone;  // the first pose is the reference's: no alignment
  auto m = eval::CompareTrajectories(est, ref, tc);
  ASSERT_TRUE(m) << m.error().message;
  std::printf(
      "7-Scenes 0-%zu frame to model at 2 cm: ATE RMSE %.2f mm (max %.2f), RPE %.2f mm, %zu lost\n",
      kFrames - 1, m->ate_rmse_m * 1e3, m->ate_max_m * 1e3, m->rpe_trans_rmse_m * 1e3,
      scan.lost_frames());
  EXPECT_EQ(scan.lost_frames(), 0u);
  // Measured: 9.4 mm over these 60 frames at 2 cm, unaligned (frame to frame, rigidly aligned, gets
  // 8.8 mm over 100: tests/tracking). The bound leaves 1.5x.
  EXPECT_LT(m->ate_rmse_m, 0.014);
}

TEST(ScanPipeline, BlockMeshStoreIsTheMapsMeshAndBadFramesAreNamed) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  Sequence s;
  ASSERT_TRUE(Load(dir.string(), s));
  const Parallel pool(2);
  ScanConfig config;
  config.track = false;  // the reference poses
  config.mesh_every = 7;
  ScanPipeline scan(config, s.K, pool);
  for (std::size_t i = 0; i < kFrames; i += 3) {
    auto r = scan.Process(s.depth[i], s.color[i], s.T_world_cam[i]);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_GT(r->dirty_blocks, 0u);
  }
  scan.FlushMesh();
  const TriangleMesh assembled = scan.meshes().Assemble();
  const TriangleMesh full = meshing::ExtractMesh(scan.map(), pool);
  EXPECT_GT(full.triangles.size(), 10000u);
  EXPECT_EQ(assembled.triangles.size(), full.triangles.size());

  // Errors name the frame and what is wrong.
  auto no_pose = ScanPipeline(config, s.K, pool).Process(s.depth[0], s.color[0]);
  ASSERT_FALSE(no_pose);
  EXPECT_NE(no_pose.error().message.find("needs a pose"), std::string::npos);
  ColorImage small;
  small.Resize(320, 240);
  auto bad = scan.Process(s.depth[0], small, s.T_world_cam[0]);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("320x240"), std::string::npos) << bad.error().message;
}

}  // namespace
}  // namespace telemesh::pipeline
