// bench fusion, the room cases: the simulator's furnished room (sim::RoomScan) seen by a
// hand-held Kinect v1 on its true trajectory, once with exact depth and once with the Kinect v1
// noise model, fused by telemesh and Open3D at 1 cm and 5 mm and scored against the room's exact
// surface (the one case of the suite with real ground truth).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>

#include <fmt/format.h>

#include "telemesh/eval/visibility.hpp"
#include "telemesh/harness/internal/fusion.hpp"
#include "telemesh/harness/internal/room.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/sim/room_scan.hpp"
#include "telemesh/sim/scene.hpp"
#include "telemesh/sim/sensor.hpp"

namespace telemesh::harness {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kProfile = "kinect-v1";
// fusion_suite.cpp fuses depth up to 4 m (Kinect v1's own range ends there too): what lies farther
// is no part of the surface a system could have reconstructed.
constexpr float kMaxDepthM = 4.0f;
// The reference views: every n-th fused frame, with its exact depth.
constexpr int kReferenceEvery = 10;
// The room's walls and floor are 0.5 m tiles; the visible part is cut per triangle (its centroid),
// so they are split into triangles of at most this edge first.
constexpr float kGtEdgeM = 0.02f;

struct RoomCase {
  const char* name;
  bool noise;
};

// Every triangle cut into n^2 by a uniform barycentric grid, n = ceil(longest edge / max_edge_m);
// the same surface, finer grained. Vertices are not shared between input triangles.
TriangleMesh Subdivide(const TriangleMesh& mesh, float max_edge_m) {
  TriangleMesh out;
  for (const Triangle& t : mesh.triangles) {
    const Eigen::Vector3f a = mesh.positions[t[0]], b = mesh.positions[t[1]],
                          c = mesh.positions[t[2]];
    const float longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    const int n = std::max(1, static_cast<int>(std::ceil(longest / max_edge_m)));
    // Row i (along b - a) holds n + 1 - i vertices j (along c - a).
    std::vector<std::uint32_t> row_start(static_cast<std::size_t>(n) + 2);
    for (int i = 0; i <= n; ++i) {
      row_start[static_cast<std::size_t>(i)] = static_cast<std::uint32_t>(out.positions.size());
      for (int j = 0; j <= n - i; ++j) {
        out.positions.push_back(a + (b - a) * (static_cast<float>(i) / static_cast<float>(n)) +
                                (c - a) * (static_cast<float>(j) / static_cast<float>(n)));
      }
    }
    const auto at = [&](int i, int j) {
      return row_start[static_cast<std::size_t>(i)] + static_cast<std::uint32_t>(j);
    };
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n - i; ++j) {
        out.triangles.push_back({at(i, j), at(i + 1, j), at(i, j + 1)});
        if (j + 1 < n - i) out.triangles.push_back({at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)});
      }
    }
  }
  return out;
}

}  // namespace

Expected<FusionFrames> RenderRoomFrames(sim::RoomScan& scan, int count, int stride,
                                        const fs::path& dir, const Parallel& pool) {
  FusionFrames f;
  f.intrinsics = scan.profile().depth_camera.intrinsics;
  RGBDFrame frame;
  for (int i = 0; i < count; ++i) {
    Transform3d T_world_cam;
    TELEMESH_RETURN_IF_ERROR(
        scan.Render(static_cast<std::int64_t>(i) * stride, pool, frame, T_world_cam));
    const fs::path png = dir / fmt::format("depth-{:05d}.png", i);
    TELEMESH_RETURN_IF_ERROR(io::WriteDepthPng(png, frame.depth.raw.view(), 1));
    f.depth.push_back(frame.depth);
    f.T_world_cam.push_back(T_world_cam);
    f.depth_paths.push_back(png.string());
  }
  return f;
}

TriangleMesh RoomSeenSurface(const TriangleMesh& room, const FusionFrames& frames,
                             const CameraModel& camera) {
  std::vector<DepthImageM> depth;
  std::vector<std::size_t> index;
  for (std::size_t i = 0; i < frames.depth.size(); i += kReferenceEvery) index.push_back(i);
  if (index.back() + 1 != frames.depth.size()) index.push_back(frames.depth.size() - 1);
  depth.resize(index.size());
  std::vector<eval::ReferenceView> views;
  for (std::size_t k = 0; k < index.size(); ++k) {
    frames.depth[index[k]].ToMetres(depth[k]);
    for (int y = 0; y < depth[k].height(); ++y) {
      for (int x = 0; x < depth[k].width(); ++x) {
        if (depth[k](x, y) > kMaxDepthM) depth[k](x, y) = 0;
      }
    }
    views.push_back({&camera, frames.T_world_cam[index[k]], &depth[k], nullptr, 0});
  }
  return eval::VisibleSubmesh(Subdivide(room, kGtEdgeM), views);
}

Status RunFusionRoom(const SuiteContext& ctx, const fs::path& scratch, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const Parallel& pool = ctx.pool;
  // 300 frames at 15 Hz (every second frame of the 30 Hz trajectory): 20 s, half a loop around
  // the room; with the peers this keeps the room's share of the suite to a few minutes.
  const int count = options.quick ? 30 : 300;
  const int stride = options.quick ? 4 : 2;
  const std::vector<float> voxels =
      options.quick ? std::vector<float>{0.01f} : std::vector<float>{0.01f, 0.005f};
  TELEMESH_ASSIGN_OR_RETURN(const sim::SensorProfile profile, sim::GetSensorProfile(kProfile));
  const PinholeIntrinsics& k = profile.depth_camera.intrinsics;
  report.input()["room"] = fmt::format(
      "the simulator's furnished room (sim::RoomScan, seed 1), hand-held {} camera {}x{} on its "
      "true trajectory, {} frames (every {} of 30 Hz), depth lens distortion off; room_*: exact "
      "depth (noise off), room-{}_*: the {} noise model; scored against the room's exact "
      "triangles (accuracy, precision) and their part seen by every {}th frame within {} m "
      "(completeness, recall)",
      kProfile, k.width, k.height, count, stride == 2 ? "2nd" : fmt::format("{}th", stride),
      kProfile, kProfile, kReferenceEvery, kMaxDepthM);

  TriangleMesh room, seen;
  std::vector<Transform3d> clean_poses;
  for (const RoomCase rc : {RoomCase{"room", false}, RoomCase{"room-kinect-v1", true}}) {
    sim::RoomScanConfig config;
    config.profile = kProfile;
    config.seed = 1;
    config.noise = rc.noise;
    config.distortion = false;  // both systems take a pinhole camera
    TELEMESH_ASSIGN_OR_RETURN(auto scan, sim::RoomScan::Create(config, pool));
    const fs::path dir = scratch / rc.name;
    std::error_code ec;
    fs::create_directories(dir, ec);
    ctx.Info(fmt::format("bench fusion: rendering {} frames of the room ({})", count,
                         rc.noise ? "Kinect v1 noise" : "exact depth"));
    const auto t0 = Clock::now();
    TELEMESH_ASSIGN_OR_RETURN(const FusionFrames frames,
                              RenderRoomFrames(*scan, count, stride, dir, pool));
    ctx.Info(fmt::format("bench fusion: rendered in {:.1f} s",
                         std::chrono::duration<double>(Clock::now() - t0).count()));
    if (!rc.noise) {
      // Ground truth from the exact frames; the noisy scan follows the same trajectory.
      sim::SceneToMesh(scan->scene(), room);
      seen = RoomSeenSurface(room, frames, scan->profile().depth_camera);
      clean_poses = frames.T_world_cam;
      ctx.Info(
          fmt::format("bench fusion: room ground truth {} triangles, {} of them seen (2 cm split)",
                      room.num_triangles(), seen.num_triangles()));
    } else {
      for (std::size_t i = 0; i < clean_poses.size(); ++i) {
        if (!(frames.T_world_cam[i].t - clean_poses[i].t).isZero(1e-9)) {
          return MakeError(ErrorCode::kInternal,
                           "bench fusion: the noisy room scan's trajectory differs from the exact "
                           "one's");
        }
      }
    }
    const fs::path frame_list = dir / "frames.txt";
    TELEMESH_RETURN_IF_ERROR(WriteFusionFrameList(frames, frame_list));
    const FusionReference truth[] = {{&room, &seen, ""}};
    for (float voxel : voxels) {
      const std::string case_name = fmt::format("{}_{}", rc.name, voxel >= 0.0095f ? "1cm" : "5mm");
      RunFusionCase(ctx, case_name, frames, frame_list, voxel, truth, scratch, report);
    }
    fs::remove_all(dir, ec);
  }
  return {};
}

}  // namespace telemesh::harness
