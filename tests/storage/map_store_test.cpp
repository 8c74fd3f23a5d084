// The map store's contract on both backends: a SQLite file and a real redis-server started here.
#include "telemesh/storage/map_store.hpp"

#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "support/redis_server.hpp"
#include "support/test_data.hpp"
#include "telemesh/storage/sqlite_map_store.hpp"

namespace telemesh::storage {
namespace {

using telemesh::testing::RedisServer;
using telemesh::testing::ScratchDir;

std::vector<std::uint8_t> Bytes(const std::string& s) { return {s.begin(), s.end()}; }

enum class Backend { kSqlite, kRedis };

class MapStoreTest : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override {
    if (GetParam() == Backend::kRedis) {
      TELEMESH_REQUIRE_REDIS();
      server_ = std::make_unique<RedisServer>();
      ASSERT_TRUE(server_->ok()) << server_->error();
    }
  }
  std::string Location() const {
    return GetParam() == Backend::kRedis ? server_->url() : (dir_.path() / "map.db").string();
  }
  // Another handle on the same store (another connection).
  std::unique_ptr<MapStore> Open(MapStoreOptions options = {}) {
    auto store = OpenMapStore(Location(), options);
    EXPECT_TRUE(store) << store.error().ToString();
    return store ? std::move(store).value() : nullptr;
  }

  ScratchDir dir_;
  std::unique_ptr<RedisServer> server_;
};

TEST_P(MapStoreTest, ApplyCountsAnUpdateOnceAndRefusesAStaleVersion) {
  auto store = Open();
  ASSERT_TRUE(store);
  auto empty = store->Get(1, -2);
  ASSERT_TRUE(empty);
  EXPECT_EQ(empty->version, 0u);
  EXPECT_TRUE(empty->view.empty());

  // Blobs are binary: zero bytes and high bytes survive.
  const std::vector<std::uint8_t> state = {0, 1, 2, 0, 255, 128}, view = Bytes("TMND\0view");
  auto r = store->Apply(1, -2, "2:10", 0, state, view);
  ASSERT_TRUE(r) << r.error().ToString();
  EXPECT_EQ(*r, ApplyResult::kApplied);
  auto one = store->Get(1, -2);
  ASSERT_TRUE(one);
  EXPECT_EQ(one->version, 1u);
  EXPECT_EQ(one->state, state);
  EXPECT_EQ(one->view, view);

  // The same scan again (a redelivery): nothing changes, whatever version it read.
  EXPECT_EQ(*store->Apply(1, -2, "2:10", 1, Bytes("x"), Bytes("y")), ApplyResult::kAlreadyApplied);
  EXPECT_EQ(*store->Apply(1, -2, "2:10", 0, Bytes("x"), Bytes("y")), ApplyResult::kAlreadyApplied);
  EXPECT_EQ(store->Get(1, -2)->version, 1u);
  EXPECT_EQ(store->Get(1, -2)->state, state);
  // A new scan that read version 0 lost the race: conflict, then a retry at version 1 applies.
  EXPECT_EQ(*store->Apply(1, -2, "2:11", 0, Bytes("s"), Bytes("v")), ApplyResult::kVersionConflict);
  EXPECT_EQ(*store->Apply(1, -2, "2:11", 1, Bytes("s"), Bytes("v")), ApplyResult::kApplied);
  EXPECT_EQ(store->Get(1, -2)->version, 2u);
  // The same scan on another node is another update.
  EXPECT_EQ(*store->Apply(0, 0, "2:10", 0, Bytes("s"), Bytes("v")), ApplyResult::kApplied);

  auto bad = store->Apply(1, -2, "scan-7", 2, Bytes("s"), Bytes("v"));
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(bad.error().message.find("'scan-7'"), std::string::npos) << bad.error().message;
}

TEST_P(MapStoreTest, TheAppliedWindowIsExactForRedeliveriesAndSmallReorders) {
  MapStoreOptions options;
  options.applied_window = 4;
  auto store = Open(options);
  ASSERT_TRUE(store);
  std::uint64_t version = 0;
  auto apply = [&](const std::string& id) {
    auto r = store->Apply(3, 3, id, version, Bytes(id), Bytes(id));
    EXPECT_TRUE(r) << r.error().ToString();
    if (r && *r == ApplyResult::kApplied) ++version;
    return r ? *r : ApplyResult::kVersionConflict;
  };
  for (int seq = 1; seq <= 10; ++seq)
    EXPECT_EQ(apply("5:" + std::to_string(seq)), ApplyResult::kApplied);
  // Redelivered: inside the window (kept ids) and below it (the high-water mark).
  EXPECT_EQ(apply("5:9"), ApplyResult::kAlreadyApplied);
  EXPECT_EQ(apply("5:2"), ApplyResult::kAlreadyApplied);
  // Out of order within the window: both count.
  EXPECT_EQ(apply("5:13"), ApplyResult::kApplied);
  EXPECT_EQ(apply("5:12"), ApplyResult::kApplied);
  EXPECT_EQ(apply("5:11"), ApplyResult::kApplied);
  EXPECT_EQ(apply("5:12"), ApplyResult::kAlreadyApplied);
  // Another robot has its own mark.
  EXPECT_EQ(apply("6:2"), ApplyResult::kApplied);
  EXPECT_EQ(store->Get(3, 3)->version, 14u);
}

TEST_P(MapStoreTest, RegionListsAndTheChangeSequence) {
  auto store = Open();
  ASSERT_TRUE(store);
  auto start = store->ChangesSince(0);
  ASSERT_TRUE(start) << start.error().ToString();
  EXPECT_EQ(start->seq, 0u);
  EXPECT_TRUE(start->nodes.empty());

  const std::pair<int, int> nodes[] = {{5, 5}, {-1, -1}, {2, 3}, {0, 0}, {-2, 0}};
  for (const auto& [ix, iy] : nodes) {
    ASSERT_EQ(*store->Apply(ix, iy, "1:1", 0, Bytes("s"), Bytes("v")), ApplyResult::kApplied);
  }
  ASSERT_EQ(*store->Apply(2, 3, "1:2", 1, Bytes("s"), Bytes("v")), ApplyResult::kApplied);

  auto region = store->List(-1, -1, 2, 3);
  ASSERT_TRUE(region) << region.error().ToString();
  ASSERT_EQ(region->size(), 3u);
  EXPECT_EQ((*region)[0], (NodeVersion{-1, -1, 1, 2}));
  EXPECT_EQ((*region)[1], (NodeVersion{0, 0, 1, 4}));
  EXPECT_EQ((*region)[2], (NodeVersion{2, 3, 2, 6}));
  EXPECT_EQ(store->List(6, 6, 9, 9)->size(), 0u);

  auto all = store->ChangesSince(0);
  ASSERT_TRUE(all);
  EXPECT_EQ(all->seq, 6u);
  ASSERT_EQ(all->nodes.size(), 5u);  // (2, 3) once, at its latest change
  for (size_t i = 1; i < all->nodes.size(); ++i)
    EXPECT_LT(all->nodes[i - 1].seq, all->nodes[i].seq);
  auto since = store->ChangesSince(4);
  ASSERT_TRUE(since);
  EXPECT_EQ(since->seq, 6u);
  ASSERT_EQ(since->nodes.size(), 2u);
  EXPECT_EQ(since->nodes[0], (NodeVersion{-2, 0, 1, 5}));
  EXPECT_EQ(since->nodes[1], (NodeVersion{2, 3, 2, 6}));
  // An already-applied update is no change.
  ASSERT_EQ(*store->Apply(0, 0, "1:1", 1, Bytes("s"), Bytes("v")), ApplyResult::kAlreadyApplied);
  EXPECT_TRUE(store->ChangesSince(6)->nodes.empty());
}

TEST_P(MapStoreTest, RobotsAndMetadata) {
  auto store = Open();
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->PutRobot(7, Bytes("old")));
  ASSERT_TRUE(store->PutRobot(2, Bytes("two")));
  ASSERT_TRUE(store->PutRobot(7, Bytes("seven")));
  auto robots = store->Robots();
  ASSERT_TRUE(robots) << robots.error().ToString();
  ASSERT_EQ(robots->size(), 2u);
  EXPECT_EQ((*robots)[0].robot, 2u);
  EXPECT_EQ((*robots)[0].state, Bytes("two"));
  EXPECT_EQ((*robots)[1].robot, 7u);
  EXPECT_EQ((*robots)[1].state, Bytes("seven"));

  ASSERT_TRUE(store->PutMeta("gps_origin", "47.3769 8.5417 408.0"));
  ASSERT_TRUE(store->PutMeta("node_size_m", "12.7"));
  EXPECT_EQ(store->GetMeta("gps_origin")->value_or(""), "47.3769 8.5417 408.0");
  EXPECT_EQ(store->GetMeta("node_size_m")->value_or(""), "12.7");
  auto missing = store->GetMeta("nothing");
  ASSERT_TRUE(missing);
  EXPECT_FALSE(missing->has_value());
}

TEST_P(MapStoreTest, TwoWritersOnOneNodeCountEveryUpdateOnce) {
  constexpr int kPerWriter = 40;
  auto writer = [&](std::uint32_t robot) {
    auto store = Open();
    ASSERT_TRUE(store);
    for (int seq = 0; seq < kPerWriter; ++seq) {
      const std::string id = std::to_string(robot) + ":" + std::to_string(seq);
      // Read, merge, apply; re-read on a conflict. Each update is applied a second time after
      // it succeeded, as a redelivery would.
      for (int attempt = 0; attempt < 1000; ++attempt) {
        auto node = store->Get(9, 9);
        ASSERT_TRUE(node) << node.error().ToString();
        std::vector<std::uint8_t> state = node->state;
        state.push_back(static_cast<std::uint8_t>(robot));
        auto r = store->Apply(9, 9, id, node->version, state, Bytes(id));
        ASSERT_TRUE(r) << r.error().ToString();
        if (*r == ApplyResult::kApplied) {
          auto again = store->Apply(9, 9, id, node->version + 1, state, Bytes(id));
          ASSERT_TRUE(again);
          EXPECT_EQ(*again, ApplyResult::kAlreadyApplied);
          break;
        }
        ASSERT_EQ(*r, ApplyResult::kVersionConflict);
      }
    }
  };
  std::thread a(writer, 1), b(writer, 2);
  a.join();
  b.join();
  auto store = Open();
  ASSERT_TRUE(store);
  auto node = store->Get(9, 9);
  ASSERT_TRUE(node);
  EXPECT_EQ(node->version, 2u * kPerWriter);
  // The merged state holds each writer's updates exactly as many times as it made them.
  EXPECT_EQ(std::count(node->state.begin(), node->state.end(), 1), kPerWriter);
  EXPECT_EQ(std::count(node->state.begin(), node->state.end(), 2), kPerWriter);
}

INSTANTIATE_TEST_SUITE_P(Both, MapStoreTest, ::testing::Values(Backend::kSqlite, Backend::kRedis),
                         [](const auto& param_info) {
                           return param_info.param == Backend::kSqlite ? "Sqlite" : "Redis";
                         });

TEST(SqliteMapStoreTest, AReopenedFileKeepsEverything) {
  ScratchDir dir;
  const std::string path = (dir.path() / "map.db").string();
  {
    auto store = OpenMapStore(path);
    ASSERT_TRUE(store) << store.error().ToString();
    ASSERT_EQ(*(*store)->Apply(4, -4, "1:100", 0, Bytes("state"), Bytes("view")),
              ApplyResult::kApplied);
    ASSERT_TRUE((*store)->PutRobot(1, Bytes("pose")));
    ASSERT_TRUE((*store)->PutMeta("node_size_m", "12.7"));
  }
  auto store = OpenMapStore(path);
  ASSERT_TRUE(store) << store.error().ToString();
  auto node = (*store)->Get(4, -4);
  ASSERT_TRUE(node);
  EXPECT_EQ(node->version, 1u);
  EXPECT_EQ(node->state, Bytes("state"));
  EXPECT_EQ(node->view, Bytes("view"));
  EXPECT_EQ((*store)->ChangesSince(0)->seq, 1u);
  EXPECT_EQ(*(*store)->Apply(4, -4, "1:100", 1, Bytes("s"), Bytes("v")),
            ApplyResult::kAlreadyApplied);
  EXPECT_EQ((*store)->Robots()->size(), 1u);
  EXPECT_EQ((*store)->GetMeta("node_size_m")->value_or(""), "12.7");
}

TEST(SqliteMapStoreTest, ABadPathOrFileNamesIt) {
  auto missing = OpenMapStore("/nonexistent-folder-telemesh/map.db");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("/nonexistent-folder-telemesh/map.db"), std::string::npos)
      << missing.error().message;

  ScratchDir dir;
  const auto junk = dir.path() / "junk.db";
  std::ofstream(junk) << std::string(4096, 'j');
  auto not_sqlite = OpenMapStore(junk.string());
  ASSERT_FALSE(not_sqlite);
  EXPECT_NE(not_sqlite.error().message.find(junk.string()), std::string::npos)
      << not_sqlite.error().message;
}

TEST(RedisMapStoreTest, ABadUrlNamesIt) {
  auto bad_port = OpenMapStore("redis://127.0.0.1:99999");
  ASSERT_FALSE(bad_port);
  EXPECT_NE(bad_port.error().message.find("99999"), std::string::npos) << bad_port.error().message;
  auto bad_db = OpenMapStore("redis://127.0.0.1:6379/x");
  ASSERT_FALSE(bad_db);
  EXPECT_NE(bad_db.error().message.find("'x'"), std::string::npos) << bad_db.error().message;
}

}  // namespace
}  // namespace telemesh::storage
