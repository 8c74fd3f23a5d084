// The room scene: a smooth hand-held trajectory, exact noise-free depth, and the TUM layout.
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "mesh_distance.hpp"
#include "support/test_data.hpp"
#include "telemesh/sim/room_scan.hpp"

namespace telemesh::sim {
namespace {

TEST(RoomScan, TrajectoryIsSmoothWithTremor) {
  const Parallel pool(1);
  auto scan = RoomScan::Create({}, pool);
  ASSERT_TRUE(scan) << scan.error().ToString();
  for (int i = 0; i < 300; ++i) {
    const Transform3d a = (*scan)->PoseAt(i / 30.0), b = (*scan)->PoseAt((i + 1) / 30.0);
    EXPECT_LT(TranslationDistance(a, b), 0.03) << i;           // < 0.9 m/s
    EXPECT_LT(RotationAngleRad(a, b) * 180 / M_PI, 3.0) << i;  // < 90 deg/s
  }
  RoomScanConfig still;
  still.tremor_m = 0;
  still.tremor_deg = 0;
  auto smooth = RoomScan::Create(still, pool);
  ASSERT_TRUE(smooth);
  const double tremor = TranslationDistance((*scan)->PoseAt(1.0), (*smooth)->PoseAt(1.0));
  EXPECT_GT(tremor, 1e-4);
  EXPECT_LT(tremor, 0.02);
}

TEST(RoomScan, NoiseFreeDepthLiesOnTheRoomAndTumFilesAreWritten) {
  const Parallel pool(2);
  RoomScanConfig cfg;
  cfg.noise = false;
  auto scan = RoomScan::Create(cfg, pool);
  ASSERT_TRUE(scan);
  testing::ScratchDir dir;
  auto writer = TumWriter::Create(dir.path(), **scan);
  ASSERT_TRUE(writer) << writer.error().ToString();
  RGBDFrame frame;
  Transform3d T;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE((*scan)->Render(i * 10, pool, frame, T));
    ASSERT_TRUE(writer->Write(i * 10 / 30.0, frame, T));
  }
  ASSERT_TRUE(writer->Close());
  TriangleMesh mesh;
  SceneToMesh((*scan)->scene(), mesh);
  const testing::MeshDistance distance(mesh);
  const CameraModel& cam = (*scan)->profile().depth_camera;
  double worst = 0;
  std::size_t n = 0;
  for (int y = 0; y < frame.depth.height(); y += 7) {
    for (int x = 0; x < frame.depth.width(); x += 7) {
      if (frame.depth.raw(x, y) == 0) continue;
      const Eigen::Vector3d p =
          T * cam.Unproject(Eigen::Vector2d(x, y), frame.depth.MetresAt(x, y));
      worst = std::max(worst, distance(p));
      ++n;
    }
  }
  EXPECT_GT(n, 5000u);
  EXPECT_LT(worst, 2e-4);  // 16-bit depth at 5000 units/m: 0.1 mm rounding along the ray
  std::ifstream gt(dir.path() / "groundtruth.txt");
  std::string line;
  int poses = 0;
  while (std::getline(gt, line)) poses += (!line.empty() && line[0] != '#') ? 1 : 0;
  EXPECT_EQ(poses, 3);
  EXPECT_TRUE(std::filesystem::exists(dir.path() / "depth" / "0.333333.png"));
  EXPECT_TRUE(std::filesystem::exists(dir.path() / "rgb" / "0.666667.png"));
  EXPECT_TRUE(std::filesystem::exists(dir.path() / "mesh.ply"));
}

}  // namespace
}  // namespace telemesh::sim
