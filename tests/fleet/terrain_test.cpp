// Terrain nodes (fleet/terrain.hpp) on the fleet simulator: robot 0's Lidar (range noise on) put
// into the world with the true poses and labelled with the true classes, its three cameras
// rendered. Measured: mesh heights against the terrain's ground height, triangles only over cells
// the scans observed, texture colours against the scene rendered from another viewpoint, bounded
// non-ground points, state and TMND round trips, and the time per scan.
#include "telemesh/fleet/terrain.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <set>
#include <tuple>

#include <gtest/gtest.h>

#include "telemesh/codec/map_node.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/sim/fleet.hpp"

namespace telemesh::fleet {
namespace {

// Robot 0's scans k in [first, first + count) with its three cameras at each sweep's middle.
struct SimScans {
  std::unique_ptr<sim::Fleet> fleet;
  Parallel pool{1};
  io::LidarScan scan;
  std::vector<Eigen::Vector3f> world;
  std::vector<std::uint8_t> ground;
  std::array<ColorImage, sim::kFleetCameras> images;
  std::vector<TerrainCamera> cameras;

  SimScans() {
    sim::FleetConfig c;
    c.robots = 1;
    c.seconds = 10;
    auto f = sim::Fleet::Create(c, pool);
    EXPECT_TRUE(f) << f.error().ToString();
    fleet = std::move(*f);
  }
  // Fills world/ground/cameras for scan `index`.
  void Load(std::int64_t index) {
    fleet->Scan(0, index, pool, scan);
    const double t0 = static_cast<double>(index) / fleet->lidar().rate_hz;
    const std::size_t n = scan.cloud.positions.size();
    world.resize(n);
    ground.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Transform3d T = fleet->PoseAt(0, t0 + scan.time_s[i]) * fleet->T_base_lidar();
      world[i] = (T * scan.cloud.positions[i].cast<double>()).cast<float>();
      ground[i] = scan.cloud.labels[i] == static_cast<std::uint8_t>(sim::TerrainClass::kGround);
    }
    const double tc = t0 + 0.5 / fleet->lidar().rate_hz;
    cameras.clear();
    for (int k = 0; k < sim::kFleetCameras; ++k) {
      fleet->RenderCamera(0, k, tc, pool, images[static_cast<std::size_t>(k)]);
      cameras.push_back({&fleet->camera(), fleet->PoseAt(0, tc) * fleet->T_base_cam(k),
                         images[static_cast<std::size_t>(k)].view()});
    }
  }
  TerrainScan Scan() const { return {world, ground, cameras}; }
};

SimScans& Sim() {
  static SimScans s;
  return s;
}

constexpr int kScans = 30;  // three seconds: about 24 m of road

// The builder after kScans scans, with timings and an independent count of ground points per
// cell (from the inputs) to check the mesh against.
struct Built {
  TerrainBuilder builder;
  std::vector<double> ms;
  std::map<std::tuple<int, int, int, int>, int> cell_points;  // (ix, iy, cx, cy) -> ground points
  std::size_t dirty_total = 0;
};

Built& Build() {
  static Built b = [] {
    Built r;
    SimScans& s = Sim();
    std::vector<NodeKey> dirty;
    const int cells = r.builder.cells_per_side();
    const double size = r.builder.config().node_size_m, cell = size / cells;
    for (int k = 0; k < kScans; ++k) {
      s.Load(k);
      const auto t0 = std::chrono::steady_clock::now();
      const Status st = r.builder.AddScan(s.Scan(), dirty);
      r.ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      EXPECT_TRUE(st.has_value());
      r.dirty_total += dirty.size();
      for (std::size_t i = 0; i < s.world.size(); ++i) {
        if (!s.ground[i]) continue;
        const NodeKey key = NodeKeyAt(s.world[i].x(), s.world[i].y(), size);
        const Eigen::Vector2d o = NodeOrigin(key, size);
        const int cx = std::min(cells - 1, static_cast<int>((s.world[i].x() - o.x()) / cell));
        const int cy = std::min(cells - 1, static_cast<int>((s.world[i].y() - o.y()) / cell));
        ++r.cell_points[{key.ix, key.iy, cx, cy}];
      }
    }
    return r;
  }();
  return b;
}

TEST(TerrainNodes, MeshHeightsFollowTheGround) {
  Built& b = Build();
  const auto& terrain = Sim().fleet->terrain();
  double sum2 = 0, worst = 0;
  std::size_t n = 0, triangles = 0;
  for (const NodeKey key : b.builder.Nodes()) {
    codec::MapNode view;
    ASSERT_TRUE(b.builder.BuildView(key, view).has_value());
    const Eigen::Vector2d o = NodeOrigin(key, view.size_m);
    for (std::size_t v = 0; v < view.vertices.size(); v += 5) {
      const double x = o.x() + view.vertices[v], y = o.y() + view.vertices[v + 1];
      const double truth = terrain.GroundHeight(x, y);
      if (!std::isfinite(truth)) continue;
      const double e = view.origin_z + view.vertices[v + 2] - truth;
      sum2 += e * e;
      worst = std::max(worst, std::abs(e));
      ++n;
    }
    triangles += view.indices.size() / 3;
  }
  const double rms = std::sqrt(sum2 / static_cast<double>(n));
  std::printf(
      "[ terrain  ] %zu nodes, %zu vertices, %zu triangles: height error RMS %.4f m, max "
      "%.4f m\n",
      b.builder.Nodes().size(), n, triangles, rms, worst);
  EXPECT_GT(n, 10000u);
  EXPECT_LT(rms, 0.03);
  EXPECT_LT(worst, 0.25);
}

TEST(TerrainNodes, TrianglesOnlyOverObservedCells) {
  Built& b = Build();
  const int cells = b.builder.cells_per_side();
  const int min_points = b.builder.config().min_cell_points;
  std::size_t observed = 0;
  for (const auto& [cell, count] : b.cell_points) observed += count >= min_points ? 1 : 0;
  std::size_t triangles = 0, unobserved = 0;
  for (const NodeKey key : b.builder.Nodes()) {
    codec::MapNode view;
    ASSERT_TRUE(b.builder.BuildView(key, view).has_value());
    const double cell = static_cast<double>(view.size_m) / cells;
    for (std::size_t t = 0; t < view.indices.size(); t += 3) {
      Eigen::Vector2d c = Eigen::Vector2d::Zero();
      for (int k = 0; k < 3; ++k) {
        const std::size_t v = 5 * view.indices[t + static_cast<std::size_t>(k)];
        c += Eigen::Vector2d(view.vertices[v], view.vertices[v + 1]) / 3.0;
      }
      const int cx = static_cast<int>(c.x() / cell), cy = static_cast<int>(c.y() / cell);
      // The test bins points in double precision, the builder in float: a point on a cell's edge
      // may land in the neighbour, so a few disagreements are allowed (counted below).
      auto it = b.cell_points.find({key.ix, key.iy, cx, cy});
      if (it == b.cell_points.end() || it->second < min_points) ++unobserved;
      // Counter-clockwise from above.
      const std::size_t a = 5 * view.indices[t], p = 5 * view.indices[t + 1],
                        q = 5 * view.indices[t + 2];
      const double cross =
          (view.vertices[p] - view.vertices[a]) * (view.vertices[q + 1] - view.vertices[a + 1]) -
          (view.vertices[p + 1] - view.vertices[a + 1]) * (view.vertices[q] - view.vertices[a]);
      EXPECT_GT(cross, 0);
    }
    triangles += view.indices.size() / 3;
  }
  // Outliers dropped by the cell estimate can leave a cell below min_points: at most a few.
  std::printf(
      "[ terrain  ] %zu cells with >= %d ground points, %zu triangles, %zu over cells "
      "the test's own binning counts as unobserved\n",
      observed, min_points, triangles, unobserved);
  EXPECT_LE(unobserved, triangles / 1000);
  EXPECT_LE(triangles, 2 * (observed + unobserved));
  EXPECT_GE(triangles, 2 * observed * 99 / 100);
}

TEST(TerrainNodes, TextureMatchesTheSceneSeenFromElsewhere) {
  Built& b = Build();
  SimScans& s = Sim();
  // A view the builder never saw: robot 0's front camera 4.5 s in (the road ahead of the scans'
  // end), compared where it sees the same ground point unoccluded.
  const double t = 4.5;
  ColorImage other;
  s.fleet->RenderCamera(0, 0, t, s.pool, other);
  const Transform3d T_world_cam = s.fleet->PoseAt(0, t) * s.fleet->T_base_cam(0);
  const Transform3d T_cam_world = T_world_cam.Inverse();
  const CameraModel& cam = s.fleet->camera();
  std::vector<double> diffs;
  std::size_t textured = 0, cells = 0;
  for (const NodeKey key : b.builder.Nodes()) {
    codec::MapNode view;
    ASSERT_TRUE(b.builder.BuildView(key, view).has_value());
    if (view.texture_jpeg.empty()) continue;
    auto tex = io::DecodeJpeg(view.texture_jpeg);
    ASSERT_TRUE(tex);
    const std::vector<std::uint8_t> quality = b.builder.TexelQuality(key);
    auto seen = [&](int x, int y) {
      x = std::clamp(x, 0, tex->width() - 1);
      y = std::clamp(y, 0, tex->height() - 1);
      return quality[static_cast<std::size_t>(y * tex->width() + x)] > 0;
    };
    const Eigen::Vector2d o = NodeOrigin(key, view.size_m);
    // One sample per triangle pair (cell), at its centre through the vertices' UVs.
    for (std::size_t tr = 0; tr < view.indices.size(); tr += 6) {
      const std::size_t a = 5 * view.indices[tr], c = 5 * view.indices[tr + 2];
      const double u = 0.5 * (view.vertices[a + 3] + view.vertices[c + 3]);
      const double v = 0.5 * (view.vertices[a + 4] + view.vertices[c + 4]);
      const int px = std::clamp(static_cast<int>(u * tex->width()), 0, tex->width() - 1);
      const int py = std::clamp(static_cast<int>(v * tex->height()), 0, tex->height() - 1);
      ++cells;
      if (!seen(px, py)) continue;  // no camera saw it
      ++textured;
      bool all_seen = true;
      for (int k = 0; k < 9; ++k) all_seen = all_seen && seen(px + k % 3 - 1, py + k / 3 - 1);
      if (!all_seen) continue;
      // Both sides averaged over the same 15 cm square (3 x 3 texels; the pixels inside its
      // projection), so that the procedural texture's fine detail does not decide the figure.
      Eigen::Vector3d got = Eigen::Vector3d::Zero();
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const Rgb8 c3 = (*tex)(std::clamp(px + dx, 0, tex->width() - 1),
                                 std::clamp(py + dy, 0, tex->height() - 1));
          got += Eigen::Vector3d(c3.r, c3.g, c3.b) / 9.0;
        }
      }
      const double gx = o.x() + (px + 0.5) * view.size_m / tex->width();
      const double gy = o.y() + view.size_m - (py + 0.5) * view.size_m / tex->height();
      const double half = 1.5 * view.size_m / tex->width();
      Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
      bool visible = true;
      for (int k = 0; k < 4 && visible; ++k) {
        const double x = gx + (k % 2 ? half : -half), y = gy + (k / 2 ? half : -half);
        const Eigen::Vector3d p(x, y, s.fleet->terrain().GroundHeight(x, y));
        const Eigen::Vector3d pc = T_cam_world * p;
        if (pc.z() < 1 || pc.z() > 15) {
          visible = false;
          break;
        }
        const Eigen::Vector2d pix = cam.Project(pc);
        visible = cam.InImage(pix);
        // Unoccluded in the other view.
        const Eigen::Vector3f eye = T_world_cam.t.cast<float>();
        const RayHit hit = s.fleet->bvh().Intersect(eye, p.cast<float>() - eye, 0.0f, 1.0f);
        if (hit.hit() && hit.t < 0.995f) visible = false;
        lo = lo.cwiseMin(pix);
        hi = hi.cwiseMax(pix);
      }
      if (!visible) continue;
      Eigen::Vector3d want = Eigen::Vector3d::Zero();
      int count = 0;
      for (int y = static_cast<int>(std::ceil(lo.y())); y <= static_cast<int>(hi.y()); ++y) {
        for (int x = static_cast<int>(std::ceil(lo.x())); x <= static_cast<int>(hi.x()); ++x) {
          if (!other.view().Contains(x, y)) continue;
          want += Eigen::Vector3d(other(x, y).r, other(x, y).g, other(x, y).b);
          ++count;
        }
      }
      if (count == 0) continue;
      want /= count;
      diffs.push_back((got - want).cwiseAbs().mean());
    }
  }
  ASSERT_GT(diffs.size(), 500u);
  std::sort(diffs.begin(), diffs.end());
  const double median = diffs[diffs.size() / 2], p90 = diffs[diffs.size() * 9 / 10];
  std::printf(
      "[ terrain  ] %zu of %zu cells textured; against another view (%zu samples): mean "
      "abs colour difference median %.1f, 90th percentile %.1f levels\n",
      textured, cells, diffs.size(), median, p90);
  // No camera looks back, and the Lidar reaches farther than max_texture_range_m.
  EXPECT_GT(textured, cells * 4 / 10);
  EXPECT_LT(median, 8.0);
  EXPECT_LT(p90, 25.0);
}

TEST(TerrainNodes, NonGroundPointsAreColouredAndBounded) {
  Built& b = Build();
  std::uint32_t points = 0, coloured = 0;
  for (const NodeKey key : b.builder.Nodes()) {
    const TerrainNodeStats st = b.builder.Stats(key);
    EXPECT_LE(st.points, b.builder.config().max_node_points);
    points += st.points;
    coloured += st.coloured_points;
  }
  std::printf("[ terrain  ] %u non-ground points kept, %u coloured by a camera\n", points,
              coloured);
  EXPECT_GT(points, 2000u);
  EXPECT_GT(coloured, points / 4);
  // A small cap holds however many scans add to a node.
  TerrainConfig small;
  small.max_node_points = 300;
  TerrainBuilder capped(small);
  SimScans& s = Sim();
  std::vector<NodeKey> dirty;
  std::uint32_t first = 0;
  for (int k = 0; k < 5; ++k) {
    s.Load(k);
    ASSERT_TRUE(capped.AddScan(s.Scan(), dirty).has_value());
    std::uint32_t total = 0;
    for (const NodeKey key : capped.Nodes()) {
      EXPECT_LE(capped.Stats(key).points, 300u);
      total += capped.Stats(key).points;
    }
    if (k == 0) first = total;
  }
  EXPECT_GT(first, 0u);
}

TEST(TerrainNodes, StateRoundTripsBitExactlyAndMergesTheNextScanTheSame) {
  Built& b = Build();
  SimScans& s = Sim();
  TerrainBuilder loaded(b.builder.config());
  TerrainBuilder copy(b.builder.config());
  std::vector<std::uint8_t> state, again;
  std::size_t smallest = SIZE_MAX, largest = 0;
  for (const NodeKey key : b.builder.Nodes()) {
    ASSERT_TRUE(b.builder.SaveState(key, state).has_value());
    smallest = std::min(smallest, state.size());
    largest = std::max(largest, state.size());
    ASSERT_TRUE(loaded.LoadState(state).has_value());
    ASSERT_TRUE(copy.LoadState(state).has_value());
    ASSERT_TRUE(loaded.SaveState(key, again).has_value());
    ASSERT_EQ(state, again) << NodeName(key);
  }
  std::printf("[ terrain  ] node states: %zu to %zu bytes\n", smallest, largest);
  // The next scan merged into the loaded nodes gives the same states as merged into a builder that
  // never left memory (here: a second copy, so the shared fixture stays as built).
  s.Load(kScans);
  std::vector<NodeKey> d1, d2;
  ASSERT_TRUE(loaded.AddScan(s.Scan(), d1).has_value());
  ASSERT_TRUE(copy.AddScan(s.Scan(), d2).has_value());
  EXPECT_EQ(d1, d2);
  EXPECT_FALSE(d1.empty());
  for (const NodeKey key : d1) {
    ASSERT_TRUE(loaded.SaveState(key, state).has_value());
    ASSERT_TRUE(copy.SaveState(key, again).has_value());
    EXPECT_EQ(state, again);
  }
  // Refusals name the field and value.
  ASSERT_TRUE(b.builder.SaveState(b.builder.Nodes().front(), state).has_value());
  TerrainConfig other;
  other.cell_m = 0.2;
  TerrainBuilder wrong(other);
  const Status e = wrong.LoadState(state);
  ASSERT_FALSE(e.has_value());
  EXPECT_NE(e.error().message.find("cell_m"), std::string::npos) << e.error().message;
  auto bad = state;
  bad[4] = 9;
  EXPECT_NE(loaded.LoadState(bad).error().message.find("version: 9"), std::string::npos);
  bad = state;
  bad.resize(bad.size() - 3);
  EXPECT_NE(loaded.LoadState(bad).error().message.find("stored_size"), std::string::npos);
  bad = state;
  bad[bad.size() / 2] ^= 0x5A;
  EXPECT_FALSE(loaded.LoadState(bad).has_value());
}

TEST(TerrainNodes, ViewRoundTripsThroughTheCodec) {
  Built& b = Build();
  std::size_t bytes = 0, nodes = 0;
  for (const NodeKey key : b.builder.Nodes()) {
    codec::MapNode view, back;
    ASSERT_TRUE(b.builder.BuildView(key, view).has_value());
    view.node_version = 3;
    std::vector<std::uint8_t> payload;
    ASSERT_TRUE(b.builder.WriteView(key, 3, payload).has_value());
    ASSERT_TRUE(codec::DecodeMapNode(payload, back).has_value());
    EXPECT_EQ(back.ix, key.ix);
    EXPECT_EQ(back.iy, key.iy);
    EXPECT_EQ(back.node_version, 3u);
    EXPECT_EQ(back.vertices, view.vertices);
    EXPECT_EQ(back.indices, view.indices);
    EXPECT_EQ(back.point_xyz, view.point_xyz);
    EXPECT_EQ(back.point_rgb, view.point_rgb);
    EXPECT_EQ(back.texture_jpeg, view.texture_jpeg);
    bytes += payload.size();
    ++nodes;
  }
  std::printf("[ terrain  ] TMND views: %zu nodes, %.1f KB per node on average\n", nodes,
              static_cast<double>(bytes) / 1024.0 / static_cast<double>(nodes));
}

TEST(TerrainNodes, TimePerScan) {
  Built& b = Build();
  std::vector<double> ms = b.ms;
  std::sort(ms.begin(), ms.end());
  double mean = 0;
  for (double m : ms) mean += m / static_cast<double>(ms.size());
  std::printf(
      "[ terrain  ] AddScan on one thread (HDL-32E, 3 cameras 640x480): mean %.2f ms, "
      "median %.2f ms, min %.2f ms, max %.2f ms over %zu scans; %.1f dirty nodes per scan\n",
      mean, ms[ms.size() / 2], ms.front(), ms.back(), ms.size(),
      static_cast<double>(b.dirty_total) / static_cast<double>(ms.size()));
  // The contract is 10 ms on a quiet machine; shared test machines get slack.
  EXPECT_LT(ms[ms.size() / 2], 40.0);
}

}  // namespace
}  // namespace telemesh::fleet
