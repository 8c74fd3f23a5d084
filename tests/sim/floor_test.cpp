// The floor of rooms: its area, a closed surface with every room's floor, a walk through every room
// that keeps clear of the walls, and the live source rendering exact depth with view culling.
#include <chrono>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "mesh_distance.hpp"
#include "telemesh/core/bvh.hpp"
#include "telemesh/sim/floor.hpp"
#include "telemesh/sim/random.hpp"
#include "telemesh/sim/room_scan.hpp"
#include "telemesh/sim/sim_source.hpp"

namespace telemesh::sim {
namespace {

double UpFloorArea(const SceneGeometry& g) {
  double area = 0;
  for (std::size_t t = 0; t < g.triangles.size(); ++t) {
    if (g.materials[t] != Material::kFloor) continue;
    const Eigen::Vector3d a = g.positions[g.triangles[t][0]].cast<double>(),
                          b = g.positions[g.triangles[t][1]].cast<double>(),
                          c = g.positions[g.triangles[t][2]].cast<double>();
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.z() > 0 && std::abs(a.z()) < 1e-6) area += 0.5 * n.norm();
  }
  return area;
}

TEST(Floor, AreaIsWithinTenPercentOfTheRequest) {
  for (const double request : {60.0, 200.0, 500.0}) {
    FloorConfig c;
    c.area_m2 = request;
    auto floor = BuildFloor(c);
    ASSERT_TRUE(floor) << floor.error().ToString();
    const double measured = UpFloorArea(floor->geometry);  // rooms, corridor and doorways
    EXPECT_NEAR(measured, request, 0.1 * request) << request;
    EXPECT_GE(floor->rooms.size(), 2u);
  }
  FloorConfig bad;
  bad.area_m2 = 5;
  auto floor = BuildFloor(bad);
  ASSERT_FALSE(floor);
  EXPECT_NE(floor.error().message.find("area: 5"), std::string::npos) << floor.error().message;
}

TEST(Floor, SurfaceIsClosedAndHoldsEveryRoomsFloor) {
  auto floor = BuildFloor({});
  ASSERT_TRUE(floor);
  EXPECT_GE(floor->rooms.size(), 6u);
  TriangleMesh mesh;
  SceneToMesh(floor->geometry, mesh);
  const TriangleBvh bvh(mesh);
  // Every room's floor is under its stand.
  for (const FloorRoom& r : floor->rooms) {
    const RayHit hit =
        bvh.Intersect({r.stand.x(), r.stand.y(), 1.0f}, {0.0f, 0.0f, -1.0f}, 0.0f, 10.0f);
    ASSERT_TRUE(hit.hit());
    EXPECT_NEAR(hit.t, 1.0f, 1e-5f);
    EXPECT_EQ(floor->geometry.materials[hit.triangle], Material::kFloor);
  }
  // Closed: rays in every direction from inside every room and along the corridor hit the surface
  // from its drawn side (the side facing the inside), none escapes through a gap.
  int rays = 0, escaped = 0, backside = 0;
  std::vector<Eigen::Vector3f> origins;
  for (const FloorRoom& r : floor->rooms) origins.push_back({r.stand.x(), r.stand.y(), 1.3f});
  for (float x = 0.5f; x < floor->corridor.max.x(); x += 1.0f) origins.push_back({x, 0.1f, 1.7f});
  for (std::size_t o = 0; o < origins.size(); ++o) {
    for (int k = 0; k < 400; ++k) {
      const std::uint64_t h = Mix64(o * 1000 + static_cast<std::uint64_t>(k));
      const float z = 2.0f * Uniform01(h) - 1.0f, phi = 6.2831853f * Uniform01(Mix64(h));
      const float s = std::sqrt(1.0f - z * z);
      const Eigen::Vector3f d(s * std::cos(phi), s * std::sin(phi), z);
      const RayHit hit = bvh.Intersect(origins[o], d, 0.0f, 100.0f);
      ++rays;
      if (!hit.hit()) {
        ++escaped;
        continue;
      }
      const Triangle& t = mesh.triangles[hit.triangle];
      const Eigen::Vector3f n = (mesh.positions[t[1]] - mesh.positions[t[0]])
                                    .cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
      backside += n.dot(d) >= 0 ? 1 : 0;
    }
  }
  EXPECT_EQ(escaped, 0) << rays;
  EXPECT_EQ(backside, 0) << rays;
}

TEST(Floor, WalkVisitsEveryRoomLooksAllAroundAndKeepsClearOfTheSurface) {
  const Parallel pool(1);
  RoomScanConfig c;
  c.floor = true;
  auto scan = RoomScan::Create(c, pool);
  ASSERT_TRUE(scan) << scan.error().ToString();
  const RoomScan& s = **scan;
  const FloorScene& f = s.floor();
  TriangleMesh mesh;
  SceneToMesh(s.scene(), mesh);
  const testing::MeshDistance distance(mesh);
  std::vector<int> quadrants(f.rooms.size(), 0);  // bit q: looked towards quadrant q in the room
  double closest = 1e9;
  const double fps = 30.0;
  const auto frames = static_cast<int>(f.duration_s * fps);
  for (int i = 0; i < frames; i += 3) {
    const Transform3d T = s.PoseAt(i / fps);
    closest = std::min(closest, distance.Within(T.t, 1.0));
    const double yaw = std::atan2(T.R(1, 2), T.R(0, 2));  // of the optical axis
    const int q = static_cast<int>(std::floor((yaw + M_PI) / (M_PI / 2))) & 3;
    for (std::size_t r = 0; r < f.rooms.size(); ++r) {
      const Aabb& in = f.rooms[r].interior;
      if (T.t.x() > in.min.x() && T.t.x() < in.max.x() && T.t.y() > in.min.y() &&
          T.t.y() < in.max.y())
        quadrants[r] |= 1 << q;
    }
    if (i + 1 < frames) {  // smooth: walking pace, hand-held turning
      const Transform3d next = s.PoseAt((i + 1) / fps);
      ASSERT_LT(TranslationDistance(T, next), 0.03) << i;
      ASSERT_LT(RotationAngleRad(T, next) * 180 / M_PI, 3.0) << i;
    }
  }
  for (std::size_t r = 0; r < f.rooms.size(); ++r) EXPECT_EQ(quadrants[r], 15) << "room " << r;
  // The camera never comes near a wall or piece of furniture; the nearest is the open door's
  // leaf, 0.4 m from the middle of the doorway.
  EXPECT_GT(closest, 0.35);
  // The walk repeats smoothly: its end pose is its start pose.
  const Transform3d a = kin::ToTransform(WalkPose(f, 0.0)),
                    b = kin::ToTransform(WalkPose(f, f.duration_s - 1e-9));
  EXPECT_LT(RotationAngleRad(a, b), 1e-6);
  EXPECT_LT((a.t.head<2>() - b.t.head<2>()).norm(), 1e-6);
  std::printf(
      "floor: %zu rooms, %.1f m^2, %zu triangles, %zu chunks; walk %.1f s; closest %.2f m\n",
      f.rooms.size(), f.floor_area_m2, s.scene().triangles.size(), s.scene().chunks.size(),
      f.duration_s, closest);
}

TEST(Floor, LiveSourceRendersExactDepthAndCullingChangesNothing) {
  const Parallel pool(2);
  auto source = OpenSimSource(
      "sim://floor?area=200&profile=realsense-d435&seed=1&imu=1&noise=0&frames=2", pool);
  ASSERT_TRUE(source) << source.error().ToString();
  EXPECT_NE((*source)->Describe().find("floor"), std::string::npos);
  ASSERT_TRUE((*source)->rig().T_rig_imu.has_value());
  FrameSet set;
  ASSERT_TRUE(*(*source)->Next(set));
  ASSERT_TRUE(*(*source)->Next(set));
  ASSERT_TRUE(set.T_world_rig_gt.has_value());
  EXPECT_EQ(set.imu.size(), 6u);  // frame set 1: the 200 Hz samples in (0, 1/30 s]
  EXPECT_FALSE(*(*source)->Next(set));

  RoomScanConfig c;
  c.floor = true;
  c.noise = false;
  auto scan = RoomScan::Create(c, pool);
  ASSERT_TRUE(scan);
  TriangleMesh mesh;
  SceneToMesh((*scan)->scene(), mesh);
  const testing::MeshDistance distance(mesh);
  SceneGeometry unchunked = (*scan)->scene();
  unchunked.chunks.clear();
  ViewRenderer culled, full;
  DepthView dc, df;
  const CameraModel& cam = (*scan)->profile().depth_camera;
  double worst = 0, culled_ms = 0, full_ms = 0, set_up = 0;
  std::size_t valid = 0, pixels = 0, different = 0;
  const int views = 16;
  for (int v = 0; v < views; ++v) {
    const double t = (v + 0.5) * (*scan)->duration_s() / views;
    const Transform3d T = (*scan)->PoseAt(t);
    const auto t0 = std::chrono::steady_clock::now();
    culled.RenderDepth((*scan)->scene(), cam, T, pool, dc);
    const auto t1 = std::chrono::steady_clock::now();
    full.RenderDepth(unchunked, cam, T, pool, df);
    const auto t2 = std::chrono::steady_clock::now();
    EXPECT_EQ(full.triangles_set_up(), unchunked.triangles.size());
    set_up += static_cast<double>(culled.triangles_set_up()) /
              static_cast<double>(unchunked.triangles.size()) / views;
    if (v > 0) {  // the first render builds the buffers
      culled_ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
      full_ms += std::chrono::duration<double, std::milli>(t2 - t1).count();
    }
    for (int y = 0; y < dc.depth.height(); ++y) {
      for (int x = 0; x < dc.depth.width(); ++x) {
        const float z = dc.depth(x, y);
        different += z != df.depth(x, y) ? 1 : 0;
        ++pixels;
        if (z <= 0) continue;
        ++valid;
        if ((x % 5) || (y % 5)) continue;
        worst = std::max(worst, distance(T * cam.Unproject(Eigen::Vector2d(x, y), z)));
      }
    }
  }
  EXPECT_EQ(different, 0u);  // culling draws exactly what is seen
  EXPECT_GT(static_cast<double>(valid), 0.97 * static_cast<double>(pixels));  // walls everywhere
  // On the exact surface, within the room's bound (docs/simulator.md). The worst pixels (under
  // 0.1 mm) are on the door leaf's 4 cm edge, a long thin face where the renderer's barycentric
  // tolerance for distorted pixels spans tens of microns.
  EXPECT_LT(worst, 2e-4);
  std::printf(
      "floor depth (848x480): worst %.1f um off the surface; %.1f %% of the triangles set up, "
      "%.2f ms per frame culled, %.2f ms drawing all\n",
      worst * 1e6, 100 * set_up, culled_ms / (views - 1), full_ms / (views - 1));
}

TEST(Floor, FrameRendersAboutAsFastAsTheRoom) {
  // Depth with the profile's noise plus registered colour, the room and the floor interleaved so
  // that both see the same machine load.
  const Parallel pool(2);
  RoomScanConfig room, floor;
  floor.floor = true;
  auto a = RoomScan::Create(room, pool), b = RoomScan::Create(floor, pool);
  ASSERT_TRUE(a && b);
  RGBDFrame frame;
  Transform3d T;
  double ms[2] = {0, 0};
  const int frames = 8;
  for (int i = 0; i <= frames; ++i) {
    for (int k = 0; k < 2; ++k) {
      RoomScan& s = k == 0 ? **a : **b;
      // Spread over the whole trajectory (room: 40 s, floor: the walk).
      const auto index = static_cast<std::int64_t>(i * s.duration_s() * 30.0 / frames);
      const auto t0 = std::chrono::steady_clock::now();
      ASSERT_TRUE(s.Render(index, pool, frame, T));
      const auto t1 = std::chrono::steady_clock::now();
      if (i > 0) ms[k] += std::chrono::duration<double, std::milli>(t1 - t0).count();
    }
  }
  ms[0] /= frames;
  ms[1] /= frames;
  std::printf("realsense-d435 depth + colour, 2 threads: room %.2f ms, floor %.2f ms per frame\n",
              ms[0], ms[1]);
  EXPECT_LT(ms[1], 2.0 * ms[0]);
}

}  // namespace
}  // namespace telemesh::sim
