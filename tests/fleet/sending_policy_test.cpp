// Seed 003 Algorithm 2 (fleet/sending_policy.hpp): equations (2) and (3) on known geometry, the
// algorithm's branches, and the traffic it saves over a minute of robot 0's path against sending
// every update, with every node the robot passed reaching the map in its final state.
#include "telemesh/fleet/sending_policy.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include <gtest/gtest.h>

#include "telemesh/fleet/terrain.hpp"
#include "telemesh/sim/fleet.hpp"

namespace telemesh::fleet {
namespace {

TEST(SendingPolicy, Equations2And3) {
  const Eigen::Vector2d v(1, 0), p(0, 0);  // heading east: the line is x = 0
  EXPECT_NEAR(OrthogonalLineDistance(v, p, {5, 3}), 5.0, 1e-12);
  EXPECT_NEAR(OrthogonalLineDistance(2 * v, p, {-4, 100}), 4.0, 1e-12);  // V need not be unit
  EXPECT_TRUE(OrthogonalLineCutsNode(v, p, {1, 7}, 4));                  // corners at x = -1 and 3
  EXPECT_FALSE(OrthogonalLineCutsNode(v, p, {3, 0}, 4));                 // x from 1 to 5
  EXPECT_FALSE(OrthogonalLineCutsNode(v, p, {-3, 0}, 4));                // x from -5 to -1
  // Heading north-east: the line x + y = 0 cuts the node at (1, 1) of side 4 (corner (-1, -1) on
  // one side, (3, 3) on the other), not the one at (5, 5).
  const Eigen::Vector2d ne(std::sqrt(0.5), std::sqrt(0.5));
  EXPECT_TRUE(OrthogonalLineCutsNode(ne, p, {1, 1}, 4));
  EXPECT_FALSE(OrthogonalLineCutsNode(ne, p, {5, 5}, 4));
  EXPECT_EQ(EstimatedTriangles({0, 0}, 10, {5, 5}, 100, 200), 200u);
  EXPECT_EQ(EstimatedTriangles({5, 0}, 10, {5, 5}, 10, 200), 0u);
}

TEST(SendingPolicy, AlgorithmTwoBranches) {
  SendingPolicy policy({.node_size_m = 10});
  const NodeKey key{0, 0};             // centre (5, 5)
  const PlanarPose far{{-40, 5}, 0};   // line x = -40: does not cut the node, 45 m away
  const PlanarPose across{{5, 5}, 0};  // line x = 5 cuts the node
  // Never sent, line away: Medium_Value (0.5) applies to both ratios.
  EXPECT_FALSE(policy.SendGround(0, far, {key, 40, 100, 100}));
  EXPECT_FALSE(policy.SendGround(0, far, {key, 60, 100, 200}));  // estimated ratio 0.3
  EXPECT_TRUE(policy.SendGround(0, far, {key, 60, 100, 100}));
  // Sent before, line away: needs (1 - 0.6) / 4 = 0.1 more, or a node within one node of the line.
  EXPECT_FALSE(policy.SendGround(0, far, {key, 65, 100, 100}));
  EXPECT_TRUE(policy.SendGround(0, far, {key, 71, 100, 100}));
  // Line across the node, sent before: needs (1 - 0.71) / 2 = 0.145 more.
  EXPECT_FALSE(policy.SendGround(0, across, {key, 80, 100, 100}));
  EXPECT_TRUE(policy.SendGround(0, across, {key, 86, 100, 100}));
  // Another robot has its own state; the line across a node it never sent: Small_Value (0.1).
  EXPECT_FALSE(policy.SendGround(1, across, {key, 9, 100, 100}));
  EXPECT_TRUE(policy.SendGround(1, across, {key, 11, 100, 100}));
  // Near the line (distance 8 < 10) but not cut: any increase goes.
  const PlanarPose near{{-3, 5}, 0};
  EXPECT_TRUE(policy.SendGround(1, near, {key, 12, 100, 100}));
  EXPECT_FALSE(policy.SendGround(1, near, {key, 12, 100, 100}));  // no increase
  // Non-ground: more than max_unsent_points since the last send.
  SendingPolicy points({.max_unsent_points = 100});
  EXPECT_FALSE(points.SendPoints(0, key, 60));
  EXPECT_FALSE(points.SendPoints(0, key, 40));
  EXPECT_TRUE(points.SendPoints(0, key, 1));
  EXPECT_FALSE(points.SendPoints(0, key, 100));
}

// Robot 0 for a minute at 10 Hz. The ground each scan observes is modelled as the cells within
// the HDL-32E's ground reach (2.5-30 m, a conservative figure from the terrain test's scans)
// of the robot, accumulated per node; bytes per node update come from the terrain builder's TMND
// views of real scans (a line fitted to bytes against triangles).
TEST(SendingPolicy, SavesTrafficOverAMinuteAndTheFinalStatesReachTheMap) {
  Parallel pool(1);
  sim::FleetConfig fc;
  fc.robots = 1;
  fc.seconds = 60;
  auto made = sim::Fleet::Create(fc, pool);
  ASSERT_TRUE(made);
  sim::Fleet& fleet = **made;
  // Bytes of a node's view against its triangles, from 8 real scans.
  TerrainBuilder builder;
  {
    io::LidarScan scan;
    std::vector<Eigen::Vector3f> world;
    std::vector<std::uint8_t> ground;
    std::array<ColorImage, sim::kFleetCameras> images;
    std::vector<NodeKey> dirty;
    for (int k = 0; k < 8; ++k) {
      fleet.Scan(0, k, pool, scan);
      const double t0 = k / fleet.lidar().rate_hz;
      world.resize(scan.cloud.positions.size());
      ground.resize(world.size());
      for (std::size_t i = 0; i < world.size(); ++i) {
        const Transform3d T = fleet.PoseAt(0, t0 + scan.time_s[i]) * fleet.T_base_lidar();
        world[i] = (T * scan.cloud.positions[i].cast<double>()).cast<float>();
        ground[i] = scan.cloud.labels[i] == 1;
      }
      std::vector<TerrainCamera> cams;
      for (int c = 0; c < sim::kFleetCameras; ++c) {
        fleet.RenderCamera(0, c, t0 + 0.05, pool, images[static_cast<std::size_t>(c)]);
        cams.push_back({&fleet.camera(), fleet.PoseAt(0, t0 + 0.05) * fleet.T_base_cam(c),
                        images[static_cast<std::size_t>(c)].view()});
      }
      ASSERT_TRUE(builder.AddScan({world, ground, cams}, dirty).has_value());
    }
  }
  double sx = 0, sy = 0, sxx = 0, sxy = 0, n = 0;
  std::vector<std::uint8_t> payload;
  for (const NodeKey key : builder.Nodes()) {
    const TerrainNodeStats st = builder.Stats(key);
    if (st.triangles == 0) continue;
    ASSERT_TRUE(builder.WriteView(key, 1, payload).has_value());
    const double x = st.triangles, y = static_cast<double>(payload.size());
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
    n += 1;
  }
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  const double intercept = (sy - slope * sx) / n;
  std::printf(
      "[ policy   ] TMND bytes per ground node view ~ %.0f + %.2f per triangle (%g nodes)\n",
      intercept, slope, n);
  ASSERT_GT(slope, 0);
  auto bytes_of = [&](std::uint32_t triangles) {
    return std::max(0.0, intercept + slope * triangles);
  };

  const double s = builder.config().node_size_m;
  const int cells = builder.cells_per_side();
  const double cell = s / cells;
  const std::uint32_t max_triangles = static_cast<std::uint32_t>(2 * cells * cells);
  const double reach = 30.0, blind = 2.5;
  std::map<NodeKey, std::vector<std::uint8_t>> observed;  // per cell: seen
  std::map<NodeKey, std::uint32_t> observed_cells;
  std::map<NodeKey, std::uint32_t> final_triangles, sent_triangles;
  SendingPolicy policy({.node_size_m = s});
  std::size_t every_msgs = 0, policy_msgs = 0;
  double every_bytes = 0, policy_bytes = 0;
  std::vector<NodeKey> flushed;
  auto send = [&](NodeKey key) {
    ++policy_msgs;
    policy_bytes += bytes_of(final_triangles[key]);
    sent_triangles[key] = final_triangles[key];
  };
  const int steps = 600;
  for (int k = 0; k < steps; ++k) {
    const Transform3d T = fleet.PoseAt(0, k / 10.0);
    const Eigen::Vector2d p = T.t.head<2>();
    const Eigen::Vector3d x_axis = T.R.col(0);
    const PlanarPose pose{p, std::atan2(x_axis.y(), x_axis.x())};
    // The nodes this scan updates and their cells.
    std::set<NodeKey> dirty;
    const NodeKey lo = NodeKeyAt(p.x() - reach, p.y() - reach, s);
    const NodeKey hi = NodeKeyAt(p.x() + reach, p.y() + reach, s);
    for (int iy = lo.iy; iy <= hi.iy; ++iy) {
      for (int ix = lo.ix; ix <= hi.ix; ++ix) {
        const NodeKey key{ix, iy};
        const Eigen::Vector2d o = NodeOrigin(key, s);
        if ((NodeCentre(key, s) - p).norm() > reach + s) continue;
        auto& seen = observed[key];
        seen.resize(static_cast<std::size_t>(cells * cells), 0);
        std::uint32_t added = 0;
        for (int cy = 0; cy < cells; ++cy) {
          for (int cx = 0; cx < cells; ++cx) {
            const double d = (o + cell * Eigen::Vector2d(cx + 0.5, cy + 0.5) - p).norm();
            auto& c = seen[static_cast<std::size_t>(cy * cells + cx)];
            if (d >= blind && d <= reach && c == 0) {
              c = 1;
              ++added;
            }
          }
        }
        observed_cells[key] += added;
        if (added > 0) dirty.insert(key);
      }
    }
    for (const NodeKey key : dirty) {
      const std::uint32_t triangles = 2 * observed_cells[key];
      final_triangles[key] = triangles;
      ++every_msgs;
      every_bytes += bytes_of(triangles);
      const std::uint32_t est = EstimatedTriangles(key, s, p, reach, max_triangles);
      if (policy.SendGround(0, pose, {key, triangles, max_triangles, est})) send(key);
    }
    policy.TakeUnsent(0, pose, false, flushed);
    for (const NodeKey key : flushed) send(key);
  }
  // The robot stops: what is still unsent goes.
  const Transform3d T = fleet.PoseAt(0, steps / 10.0);
  policy.TakeUnsent(0, {T.t.head<2>(), 0}, true, flushed);
  for (const NodeKey key : flushed) send(key);

  std::size_t stale = 0;
  for (const auto& [key, tri] : final_triangles) stale += sent_triangles[key] == tri ? 0 : 1;
  std::printf(
      "[ policy   ] robot 0, 60 s at 10 Hz, %zu ground nodes: every update %zu messages "
      "%.1f MB; Algorithm 2 %zu messages %.1f MB (%.0f%% of the messages, %.0f%% of the "
      "bytes saved)\n",
      final_triangles.size(), every_msgs, every_bytes / 1e6, policy_msgs, policy_bytes / 1e6,
      100.0 * (1.0 - static_cast<double>(policy_msgs) / static_cast<double>(every_msgs)),
      100.0 * (1.0 - policy_bytes / every_bytes));
  EXPECT_EQ(stale, 0u) << "nodes whose final state never reached the map";
  EXPECT_LT(policy_msgs, every_msgs / 2);
  EXPECT_LT(policy_bytes, every_bytes / 2);
}

}  // namespace
}  // namespace telemesh::fleet
