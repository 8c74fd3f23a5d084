// The scan's map beyond one session in memory: blocks swapped to disk and back leave the map and
// its meshes exactly as without swapping; a map saved and resumed continues exactly where it
// stopped; and a separate colour camera is registered to the depth pixels.
#include <unistd.h>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "telemesh/fusion/map_file.hpp"
#include "telemesh/pipeline/scan.hpp"
#include "telemesh/pipeline/scan_input.hpp"
#include "telemesh/sim/room_scan.hpp"

namespace telemesh::pipeline {
namespace {

struct Frames {
  PinholeIntrinsics K;
  std::vector<DepthImage> depth;
  std::vector<ColorImage> color;
  std::vector<Transform3d> T_world_cam;
};

// Every 15th frame of the simulated room's first 24 s (a good part of its loop), noise-free and
// without lens distortion, at the true poses.
const Frames& RoomFrames() {
  static const Frames frames = [] {
    Frames f;
    const Parallel pool(2);
    sim::RoomScanConfig config;
    config.noise = false;
    config.distortion = false;
    auto scan = sim::RoomScan::Create(config, pool);
    EXPECT_TRUE(scan) << scan.error().message;
    f.K = (*scan)->profile().depth_camera.intrinsics;
    RGBDFrame frame;
    Transform3d T;
    for (int i = 0; i < 48; ++i) {
      EXPECT_TRUE((*scan)->Render(i * 15, pool, frame, T));
      f.depth.push_back(frame.depth);
      f.color.push_back(frame.color);
      f.T_world_cam.push_back(T);
    }
    return f;
  }();
  return frames;
}

// A camera walking 12 m along a wall 1 m to its side (looking at it): far more scene than a swap
// radius covers.
const Frames& CorridorFrames() {
  static const Frames frames = [] {
    Frames f;
    f.K = PinholeIntrinsics::FromFov(160, 120, 60.0, 46.0);
    Eigen::Matrix3d R;
    R.col(0) = Eigen::Vector3d(1, 0, 0);
    R.col(1) = Eigen::Vector3d(0, 0, -1);
    R.col(2) = Eigen::Vector3d(0, 1, 0);
    for (int i = 0; i < 48; ++i) {
      const double x0 = 0.25 * i;
      DepthImage depth{Image<std::uint16_t>(160, 120, 1000), 1000.0f};
      ColorImage color(160, 120, Rgb8{});
      for (int v = 0; v < 120; ++v) {
        for (int u = 0; u < 160; ++u) {
          const double x = x0 + (u - f.K.cx) / f.K.fx, z = -(v - f.K.cy) / f.K.fy;
          color(u, v) = {static_cast<std::uint8_t>(128 + 100 * std::sin(9 * x)),
                         static_cast<std::uint8_t>(128 + 100 * std::cos(7 * z)), 90};
        }
      }
      f.depth.push_back(std::move(depth));
      f.color.push_back(std::move(color));
      f.T_world_cam.push_back(Transform3d::FromRt(R, Eigen::Vector3d(x0, 0, 0)));
    }
    return f;
  }();
  return frames;
}

ScanConfig ReferencePoses() {
  ScanConfig c;
  c.track = false;
  c.tsdf.max_depth_m = 1.8f;  // so that the room is larger than the swap radius
  return c;
}

std::filesystem::path TempPath(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("telemesh-scan-map-" + std::to_string(getpid()) + "-" + name);
}

void ExpectSameVolume(const fusion::TsdfVolume& a, const fusion::TsdfVolume& b) {
  ASSERT_EQ(a.num_blocks(), b.num_blocks());
  std::size_t same = 0;
  for (std::size_t i = 0; i < a.num_blocks(); ++i) {
    const std::int64_t j = b.FindId(a.block(i).index);
    ASSERT_GE(j, 0);
    const auto& x = a.block(i);
    const auto& y = b.block(static_cast<std::size_t>(j));
    same += std::memcmp(x.tsdf.data(), y.tsdf.data(), sizeof(x.tsdf)) == 0 &&
            std::memcmp(x.weight.data(), y.weight.data(), sizeof(x.weight)) == 0 &&
            std::memcmp(a.color(i)->data(), b.color(static_cast<std::size_t>(j))->data(),
                        sizeof(fusion::TsdfColorBlock)) == 0;
  }
  EXPECT_EQ(same, a.num_blocks());
}

TEST(ScanMap, SwappingToDiskLeavesTheMapAndItsMeshesUnchanged) {
  const Frames& f = CorridorFrames();
  const Parallel pool(2);
  ScanPipeline plain(ReferencePoses(), f.K, pool), swapped(ReferencePoses(), f.K, pool);
  const auto pack = TempPath("swap.pack");
  ASSERT_FALSE(swapped.EnableSwap(pack, swapped.MinSwapRadius() - 0.1f));
  ASSERT_TRUE(swapped.EnableSwap(pack, swapped.MinSwapRadius(), 0.0f));
  std::size_t most_in_memory = 0, most_on_disk = 0;
  for (std::size_t i = 0; i < f.depth.size(); ++i) {
    ASSERT_TRUE(plain.Process(f.depth[i], f.color[i], f.T_world_cam[i]));
    auto r = swapped.Process(f.depth[i], f.color[i], f.T_world_cam[i]);
    ASSERT_TRUE(r) << r.error().message;
    most_in_memory = std::max(most_in_memory, swapped.map().num_blocks());
    most_on_disk = std::max(most_on_disk, swapped.swapped_blocks());
  }
  // Blocks did leave memory, and fewer were held at once than the whole map has.
  EXPECT_GT(most_on_disk, plain.map().num_blocks() / 5);
  EXPECT_LT(most_in_memory, plain.map().num_blocks() * 9 / 10);
  EXPECT_EQ(swapped.map().num_blocks() + swapped.swapped_blocks(), plain.map().num_blocks());
  // The same meshes, block by block.
  const TriangleMesh a = plain.meshes().Assemble(), b = swapped.meshes().Assemble();
  ASSERT_EQ(a.num_triangles(), b.num_triangles());
  ASSERT_EQ(a.positions.size(), b.positions.size());
  EXPECT_EQ(std::memcmp(a.positions.data(), b.positions.data(),
                        a.positions.size() * sizeof(a.positions[0])),
            0);
  // And the same voxels once the swap file's blocks are counted in (through a map file).
  const auto map = TempPath("swapped.tmap");
  ASSERT_TRUE(fusion::SaveMap(map, swapped.map(), swapped.swap(), {}));
  auto loaded = fusion::LoadMap(map, ReferencePoses().tsdf);
  ASSERT_TRUE(loaded) << loaded.error().message;
  ExpectSameVolume(plain.map(), loaded->volume);
  std::filesystem::remove(map);
  std::filesystem::remove(pack);
}

TEST(ScanMap, AResumedScanContinuesWhereTheSavedOneStopped) {
  const Frames& f = RoomFrames();
  const Parallel pool(2);
  const std::size_t half = f.depth.size() / 2;
  ScanPipeline whole(ReferencePoses(), f.K, pool), first(ReferencePoses(), f.K, pool);
  for (std::size_t i = 0; i < f.depth.size(); ++i) {
    ASSERT_TRUE(whole.Process(f.depth[i], f.color[i], f.T_world_cam[i]));
    if (i < half) {
      ASSERT_TRUE(first.Process(f.depth[i], f.color[i], f.T_world_cam[i]));
    }
  }
  const auto map = TempPath("resume.tmap");
  fusion::MapInfo info;
  info.frames = half;
  info.T_world_cam_last = first.trajectory().back();
  ASSERT_TRUE(fusion::SaveMap(map, first.map(), nullptr, info));
  auto loaded = fusion::LoadMap(map, ReferencePoses().tsdf);
  ASSERT_TRUE(loaded) << loaded.error().message;
  ScanPipeline second(ReferencePoses(), f.K, pool);
  ASSERT_TRUE(second.Resume(std::move(loaded->volume), *loaded->info.T_world_cam_last));
  for (std::size_t i = half; i < f.depth.size(); ++i) {
    ASSERT_TRUE(second.Process(f.depth[i], f.color[i], f.T_world_cam[i]));
  }
  ExpectSameVolume(whole.map(), second.map());
  // Resuming re-meshes the loaded blocks: the store holds the whole map's mesh.
  EXPECT_EQ(second.meshes().Assemble().num_triangles(), whole.meshes().Assemble().num_triangles());
  // A map of another voxel size is refused.
  ScanConfig coarse = ReferencePoses();
  coarse.tsdf.voxel_m = 0.04f;
  ScanPipeline other(coarse, f.K, pool);
  auto again = fusion::LoadMap(map, ReferencePoses().tsdf);
  ASSERT_TRUE(again);
  const Status refused = other.Resume(std::move(again->volume), Transform3d());
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("0.02"), std::string::npos) << refused.error().message;
  std::filesystem::remove(map);
}

TEST(ScanFrameAdapter, RegistersASeparateColourCameraToTheDepthPixels) {
  SensorCalibration s;
  s.depth_camera.intrinsics = PinholeIntrinsics::FromFov(160, 120, 70.0, 55.0);
  s.color_camera.intrinsics = PinholeIntrinsics::FromFov(200, 150, 80.0, 62.0);
  s.T_color_depth = Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.05, 0, 0));
  s.depth_units_per_m = 1000;
  RGBDFrame frame;
  frame.depth.raw = Image<std::uint16_t>(160, 120, 1000);  // a wall 1 m away
  frame.depth.units_per_m = 1000;
  frame.color = ColorImage(200, 150, Rgb8{});
  for (int y = 0; y < 150; ++y) {
    for (int x = 0; x < 200; ++x) {
      frame.color(x, y) = {static_cast<std::uint8_t>(x), static_cast<std::uint8_t>(y), 7};
    }
  }
  ScanFrameAdapter adapter(s);
  DepthImage depth;
  ColorImage color;
  adapter.Prepare(frame, true, Parallel(2), depth, color);
  ASSERT_EQ(color.width(), 160);
  ASSERT_EQ(color.height(), 120);
  EXPECT_EQ(depth.raw(80, 60), 1000);
  // Depth pixel (u, v) sees (x, y, 1); the colour camera sees it at x - 0.05.
  double worst = 0;
  int compared = 0;
  for (int v = 5; v < 115; v += 9) {
    for (int u = 5; u < 155; u += 9) {
      const PinholeIntrinsics& kd = s.depth_camera.intrinsics;
      const PinholeIntrinsics& kc = s.color_camera.intrinsics;
      const double x = (u - kd.cx) / kd.fx - 0.05, y = (v - kd.cy) / kd.fy;
      const double uc = kc.fx * x + kc.cx, vc = kc.fy * y + kc.cy;
      if (uc < 0 || vc < 0 || uc > 199 || vc > 149) continue;
      worst = std::max(worst, std::abs(color(u, v).r - uc));
      worst = std::max(worst, std::abs(color(u, v).g - vc));
      EXPECT_EQ(color(u, v).b, 7);
      ++compared;
    }
  }
  EXPECT_GT(compared, 100);
  EXPECT_LT(worst, 1.0);
  // Without colour asked for, none comes back.
  adapter.Prepare(frame, false, Parallel(2), depth, color);
  EXPECT_TRUE(color.empty());
}

}  // namespace
}  // namespace telemesh::pipeline
