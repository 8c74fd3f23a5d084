// The fleet's pipeline end to end: simulated robots through the broker, segmentation and
// reconstruction workers into a map store, in one process (in-process queues and a SQLite file)
// and over a real redis-server; a redelivered scan changes nothing.
#include "telemesh/fleet/run.hpp"

#include <map>

#include <gtest/gtest.h>

#include "support/redis_server.hpp"
#include "support/test_data.hpp"
#include "telemesh/codec/map_node.hpp"
#include "telemesh/fleet/georef.hpp"
#include "telemesh/fleet/ground.hpp"

namespace telemesh::fleet {
namespace {

using testing::ScratchDir;

FleetRunConfig SmallFleet(const std::string& store, int robots, int frames) {
  FleetRunConfig c;
  for (int k = 0; k < robots; ++k)
    c.sources.push_back("sim://fleet?robots=" + std::to_string(robots) +
                        "&robot=" + std::to_string(k) + "&seconds=60&camera_hz=5");
  c.source_options.pace = 0;
  c.source_options.frames = frames;
  c.store = store;
  return c;
}

// Every node decodes, and its view is current (the end of stream refreshed what the policy held).
void ExpectCurrentViews(storage::MapStore& store, std::size_t& nodes, std::size_t& triangles) {
  auto list = store.List(INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX);
  ASSERT_TRUE(list) << list.error().ToString();
  nodes = list->size();
  triangles = 0;
  codec::MapNode node;
  for (const storage::NodeVersion& v : *list) {
    auto r = store.Get(v.ix, v.iy);
    ASSERT_TRUE(r);
    ASSERT_TRUE(codec::DecodeMapNode(r->view, node)) << v.ix << "_" << v.iy;
    EXPECT_EQ(node.ix, v.ix);
    EXPECT_EQ(node.iy, v.iy);
    EXPECT_EQ(ViewVersion(r->view), r->version) << "node " << v.ix << "_" << v.iy;
    triangles += node.indices.size() / 3;
  }
}

TEST(FleetRun, TwoSimulatedRobotsInOneProcessFillTheMap) {
  ScratchDir dir;
  const Parallel pool(2);
  FleetRunConfig c = SmallFleet((dir.path() / "map.db").string(), 2, 6);
  auto stats = RunFleet(c, pool);
  ASSERT_TRUE(stats) << stats.error().ToString();
  ASSERT_EQ(stats->robots.size(), 2u);
  EXPECT_EQ(stats->robots[0].frames, 6u);
  EXPECT_EQ(stats->robots[1].frames, 6u);
  EXPECT_EQ(stats->segment.scans, 12u);
  EXPECT_EQ(stats->reconstruct.scans, 12u);
  EXPECT_EQ(stats->reconstruct.ends, 2u);
  EXPECT_EQ(stats->segment.dead_letters + stats->reconstruct.dead_letters, 0u);
  EXPECT_EQ(stats->final_lag, 0u);
  EXPECT_GT(stats->nodes, 20u);
  auto store = storage::OpenMapStore(c.store);
  ASSERT_TRUE(store);
  std::size_t nodes = 0, triangles = 0;
  ExpectCurrentViews(**store, nodes, triangles);
  EXPECT_EQ(nodes, stats->nodes);
  EXPECT_GT(triangles, 10000u);
  auto robots = (*store)->Robots();
  ASSERT_TRUE(robots);
  EXPECT_EQ(robots->size(), 2u);
  std::printf(
      "2 robots x 6 scans: %zu nodes, %zu triangles, %llu views (%.1f KB), %llu node "
      "updates; segment %.1f ms, reconstruct %.1f ms per scan (store %.1f)\n",
      nodes, triangles, static_cast<unsigned long long>(stats->reconstruct.views),
      static_cast<double>(stats->reconstruct.view_bytes) / 1024.0,
      static_cast<unsigned long long>(stats->reconstruct.nodes_applied),
      stats->segment.process_ms / 12.0, stats->reconstruct.process_ms / 12.0,
      stats->reconstruct.store_ms / 12.0);
}

TEST(FleetRun, ARedeliveredScanChangesNoNode) {
  ScratchDir dir;
  const Parallel pool(2);
  auto store = storage::OpenMapStore((dir.path() / "map.db").string());
  ASSERT_TRUE(store);
  MemoryBroker broker;
  RobotSourceOptions so;
  so.pace = 0;
  so.frames = 2;
  auto source = OpenRobotSource("sim://fleet?robots=1&robot=0&camera_hz=5", so, pool);
  ASSERT_TRUE(source);
  auto client = RobotClient::Create(**source, broker, **store);
  ASSERT_TRUE(client);
  ASSERT_TRUE(*(*client)->Step());
  WorkerConfig wc;
  wc.block_ms = 10;
  wc.role = WorkerRole::kSegment;
  Worker segment(wc, broker, **store);
  wc.role = WorkerRole::kReconstruct;
  Worker reconstruct(wc, broker, **store);
  for (int i = 0; i < 5 && reconstruct.stats().scans < 1; ++i) {
    ASSERT_TRUE(segment.Poll());
    ASSERT_TRUE(reconstruct.Poll());
  }
  ASSERT_EQ(reconstruct.stats().scans, 1u);
  const std::uint64_t applied = reconstruct.stats().nodes_applied;
  auto before = (*store)->List(INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX);
  ASSERT_TRUE(before);
  ASSERT_FALSE(before->empty());
  // The same segmented scan once more, as a redelivery after a worker died before its ack would.
  ASSERT_TRUE(broker.EnsureGroup(SegmentedStream(0), "probe"));
  auto seg = broker.Read("probe", "p", std::vector<std::string>{SegmentedStream(0)}, 1, 0);
  ASSERT_TRUE(seg);
  ASSERT_EQ(seg->size(), 1u);
  ASSERT_TRUE(broker.Publish(SegmentedStream(0), (*seg)[0].payload, 0));
  for (int i = 0; i < 5 && reconstruct.stats().scans < 2; ++i) ASSERT_TRUE(reconstruct.Poll());
  ASSERT_EQ(reconstruct.stats().scans, 2u);
  // Nodes the second merge changed in memory were refused by the store as already applied; the
  // others (non-ground voxels already held) did not change at all.
  EXPECT_GT(reconstruct.stats().already_applied, before->size() / 2);
  auto after = (*store)->List(INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX);
  ASSERT_TRUE(after);
  EXPECT_EQ(*after, *before);
  EXPECT_EQ(reconstruct.stats().nodes_applied, applied);
}

TEST(FleetRun, OverRedisTheSameRunGivesTheSameMap) {
  TELEMESH_REQUIRE_REDIS();
  testing::RedisServer redis;
  ASSERT_TRUE(redis.ok()) << redis.error();
  ScratchDir dir;
  const Parallel pool(2);
  FleetRunConfig local = SmallFleet((dir.path() / "map.db").string(), 1, 4);
  FleetRunConfig cluster = SmallFleet(redis.url(), 1, 4);
  cluster.broker = redis.url();
  cluster.reconstruct_workers = 2;
  auto a = RunFleet(local, pool);
  ASSERT_TRUE(a) << a.error().ToString();
  auto b = RunFleet(cluster, pool);
  ASSERT_TRUE(b) << b.error().ToString();
  EXPECT_EQ(b->reconstruct.scans, 4u);
  EXPECT_EQ(b->final_lag, 0u);
  EXPECT_EQ(a->nodes, b->nodes);
  auto sa = storage::OpenMapStore(local.store);
  auto sb = storage::OpenMapStore(cluster.store);
  ASSERT_TRUE(sa && sb);
  std::size_t na = 0, ta = 0, nb = 0, tb = 0;
  ExpectCurrentViews(**sa, na, ta);
  ExpectCurrentViews(**sb, nb, tb);
  EXPECT_EQ(na, nb);
  // Two reconstruction workers merge the same scans in another order (and the cells' outlier tests
  // see them in that order): nearly the same cells.
  EXPECT_NEAR(static_cast<double>(tb), static_cast<double>(ta), 0.02 * static_cast<double>(ta));
}

}  // namespace
}  // namespace telemesh::fleet
