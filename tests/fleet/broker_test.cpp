// The broker's delivery rules, checked on both implementations (Redis Streams on a real
// redis-server started by the test, and the in-process queues), plus Redis restarts and AUTH.
#include "telemesh/fleet/broker.hpp"

#include <atomic>
#include <chrono>
#include <map>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "support/redis_server.hpp"

namespace telemesh::fleet {
namespace {

using telemesh::testing::RedisServer;
using telemesh::testing::RedisServerOptions;
using Clock = std::chrono::steady_clock;

std::vector<std::uint8_t> Bytes(const std::string& s) { return {s.begin(), s.end()}; }
std::string Text(const std::vector<std::uint8_t>& b) { return {b.begin(), b.end()}; }

enum class Kind { kMemory, kRedis };

class BrokerTest : public ::testing::TestWithParam<Kind> {
 protected:
  void SetUp() override {
    if (GetParam() == Kind::kRedis) {
      TELEMESH_REQUIRE_REDIS();
      server_ = std::make_unique<RedisServer>();
      ASSERT_TRUE(server_->ok()) << server_->error();
    }
  }

  // A broker "connection": a new Redis connection, or the one shared in-process broker.
  Broker& Open() {
    if (GetParam() == Kind::kMemory) {
      if (!memory_) memory_ = std::make_unique<MemoryBroker>();
      return *memory_;
    }
    auto b = RedisBroker::Connect(server_->url());
    EXPECT_TRUE(b) << b.error().ToString();
    redis_.push_back(std::move(b).value());
    return *redis_.back();
  }

  std::unique_ptr<RedisServer> server_;
  std::unique_ptr<MemoryBroker> memory_;
  std::vector<std::unique_ptr<RedisBroker>> redis_;
};

TEST_P(BrokerTest, EveryEntryReachesOneConsumerOfTheGroupOnce) {
  Broker& producer = Open();
  Broker& a = Open();
  Broker& b = Open();
  ASSERT_TRUE(producer.EnsureGroup("scans:1", "segment"));
  constexpr int kEntries = 300;
  std::thread publish([&] {
    for (int i = 0; i < kEntries; ++i) {
      ASSERT_TRUE(producer.Publish("scans:1", Bytes("scan " + std::to_string(i)), 0));
    }
  });
  std::mutex mutex;
  std::map<std::string, int> seen;
  std::atomic<int> total{0};
  std::map<std::string, int> per_consumer;
  auto consume = [&](Broker& broker, const std::string& name) {
    const std::vector<std::string> streams = {"scans:1"};
    const auto deadline = Clock::now() + std::chrono::seconds(20);
    while (total.load() < kEntries && Clock::now() < deadline) {
      auto got = broker.Read("segment", name, streams, 7, 50);
      ASSERT_TRUE(got) << got.error().ToString();
      for (const StreamEntry& e : *got) {
        EXPECT_EQ(e.deliveries, 1u);
        ASSERT_TRUE(broker.Ack(e.stream, "segment", e.id));
        std::lock_guard lock(mutex);
        ++seen[Text(e.payload)];
        ++per_consumer[name];
        ++total;
      }
    }
  };
  std::thread ta(consume, std::ref(a), "a");
  std::thread tb(consume, std::ref(b), "b");
  publish.join();
  ta.join();
  tb.join();
  ASSERT_EQ(seen.size(), static_cast<size_t>(kEntries));
  for (const auto& [payload, n] : seen) EXPECT_EQ(n, 1) << payload;
  EXPECT_EQ(per_consumer["a"] + per_consumer["b"], kEntries);
  auto lag = producer.Lag("scans:1", "segment");
  ASSERT_TRUE(lag) << lag.error().ToString();
  EXPECT_EQ(lag->undelivered, 0u);
  EXPECT_EQ(lag->pending, 0u);
}

TEST_P(BrokerTest, UnackedEntriesOfAStoppedConsumerAreClaimedAfterTheIdleTime) {
  Broker& broker = Open();
  Broker& live = Open();
  ASSERT_TRUE(broker.EnsureGroup("scans:2", "reconstruct"));
  std::vector<std::string> ids;
  for (int i = 0; i < 5; ++i)
    ids.push_back(*broker.Publish("scans:2", Bytes(std::to_string(i)), 0));
  const std::vector<std::string> streams = {"scans:2"};
  auto got = broker.Read("reconstruct", "dead-worker", streams, 10, 0);
  ASSERT_TRUE(got);
  ASSERT_EQ(got->size(), 5u);
  ASSERT_TRUE(broker.Ack("scans:2", "reconstruct", ids[0]));
  ASSERT_TRUE(broker.Ack("scans:2", "reconstruct", ids[1]));
  // The dead worker stops here. Not idle long enough yet: nothing to claim.
  auto early = live.Claim("scans:2", "reconstruct", "live", 300, 10);
  ASSERT_TRUE(early) << early.error().ToString();
  EXPECT_TRUE(early->empty());
  std::this_thread::sleep_for(std::chrono::milliseconds(350));
  auto claimed = live.Claim("scans:2", "reconstruct", "live", 300, 10);
  ASSERT_TRUE(claimed) << claimed.error().ToString();
  ASSERT_EQ(claimed->size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ((*claimed)[i].id, ids[i + 2]);
    EXPECT_EQ(Text((*claimed)[i].payload), std::to_string(i + 2));
    EXPECT_EQ((*claimed)[i].deliveries, 2u);
  }
  // Claimed again by a third consumer: a third delivery, the count a caller dead-letters on.
  std::this_thread::sleep_for(std::chrono::milliseconds(350));
  auto again = live.Claim("scans:2", "reconstruct", "third", 300, 1);
  ASSERT_TRUE(again);
  ASSERT_EQ(again->size(), 1u);
  EXPECT_EQ(again->front().deliveries, 3u);
  for (const auto& e : *claimed) ASSERT_TRUE(live.Ack(e.stream, "reconstruct", e.id));
  auto lag = live.Lag("scans:2", "reconstruct");
  ASSERT_TRUE(lag);
  EXPECT_EQ(lag->pending, 0u);
  EXPECT_EQ(lag->undelivered, 0u);
}

TEST_P(BrokerTest, DeadLettersCarryTheReasonAndThePayload) {
  Broker& broker = Open();
  ASSERT_TRUE(broker.EnsureGroup("scans:3", "segment"));
  const std::string id = *broker.Publish("scans:3", Bytes("not a frame"), 0);
  const std::vector<std::string> streams = {"scans:3"};
  auto got = broker.Read("segment", "w", streams, 1, 0);
  ASSERT_TRUE(got);
  ASSERT_EQ(got->size(), 1u);
  ASSERT_TRUE(broker.DeadLetter("segment", got->front(), "bad magic 0x20746f6e"));
  auto lag = broker.Lag("scans:3", "segment");
  ASSERT_TRUE(lag);
  EXPECT_EQ(lag->pending, 0u);  // acked

  ASSERT_TRUE(broker.EnsureGroup("scans:3:dead", "audit"));
  const std::vector<std::string> dead = {"scans:3:dead"};
  auto letters = broker.Read("audit", "a", dead, 10, 0);
  ASSERT_TRUE(letters);
  ASSERT_EQ(letters->size(), 1u);
  EXPECT_EQ(Text(letters->front().payload), "not a frame");
  auto fields = ParseDeadLetter(letters->front());
  ASSERT_TRUE(fields) << fields.error().ToString();
  EXPECT_EQ(fields->reason, "bad magic 0x20746f6e");
  EXPECT_EQ(fields->source_stream, "scans:3");
  EXPECT_EQ(fields->source_id, id);
  EXPECT_EQ(fields->deliveries, 1u);
  // An ordinary entry is not a dead letter.
  EXPECT_FALSE(ParseDeadLetter(got->front()));
}

TEST_P(BrokerTest, MaxlenBoundsTheStream) {
  Broker& broker = Open();
  ASSERT_TRUE(broker.EnsureGroup("scans:4", "segment"));
  for (int i = 0; i < 2000; ++i) ASSERT_TRUE(broker.Publish("scans:4", Bytes("x"), 50));
  auto lag = broker.Lag("scans:4", "segment");
  ASSERT_TRUE(lag) << lag.error().ToString();
  // Redis's "~" trims whole nodes of 100 entries: at least maxlen, at most about a node more.
  EXPECT_GE(lag->length, 50u);
  EXPECT_LE(lag->length, 150u);
  EXPECT_EQ(lag->undelivered, lag->length);
  // The newest entries are the ones kept.
  const std::string last = *broker.Publish("scans:4", Bytes("last"), 50);
  const std::vector<std::string> streams = {"scans:4"};
  auto got = broker.Read("segment", "w", streams, 1000, 0);
  ASSERT_TRUE(got);
  ASSERT_FALSE(got->empty());
  EXPECT_EQ(got->back().id, last);
  EXPECT_LE(got->size(), 151u);
}

TEST_P(BrokerTest, LagCountsUndeliveredAndPending) {
  Broker& broker = Open();
  ASSERT_TRUE(broker.EnsureGroup("scans:5", "segment"));
  ASSERT_TRUE(broker.EnsureGroup("scans:5", "segment"));  // an existing group is fine
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(broker.Publish("scans:5", Bytes("x"), 0));
  const std::vector<std::string> streams = {"scans:5"};
  auto got = broker.Read("segment", "w", streams, 4, 0);
  ASSERT_TRUE(got);
  ASSERT_EQ(got->size(), 4u);
  ASSERT_TRUE(broker.Ack("scans:5", "segment", got->front().id));
  auto lag = broker.Lag("scans:5", "segment");
  ASSERT_TRUE(lag) << lag.error().ToString();
  EXPECT_EQ(lag->length, 10u);
  EXPECT_EQ(lag->undelivered, 6u);
  EXPECT_EQ(lag->pending, 3u);
  EXPECT_EQ(lag->total(), 9u);
  auto missing = broker.Lag("scans:5", "nobody");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("nobody"), std::string::npos) << missing.error().message;
}

TEST_P(BrokerTest, ReadWaitsForBlockMsThenReturnsNothing) {
  Broker& broker = Open();
  ASSERT_TRUE(broker.EnsureGroup("scans:6", "segment"));
  const std::vector<std::string> streams = {"scans:6"};
  const auto t0 = Clock::now();
  auto got = broker.Read("segment", "w", streams, 1, 200);
  const double waited_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  ASSERT_TRUE(got);
  EXPECT_TRUE(got->empty());
  EXPECT_GE(waited_ms, 180.0);
  EXPECT_LT(waited_ms, 2000.0);
  // A publish during the wait ends it.
  Broker& producer = Open();
  std::thread later([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    ASSERT_TRUE(producer.Publish("scans:6", Bytes("now"), 0));
  });
  auto woke = broker.Read("segment", "w", streams, 1, 5000);
  later.join();
  ASSERT_TRUE(woke);
  ASSERT_EQ(woke->size(), 1u);
  EXPECT_EQ(Text(woke->front().payload), "now");
  // A group that does not exist is an error naming it.
  auto nogroup = broker.Read("nogroup", "w", streams, 1, 0);
  ASSERT_FALSE(nogroup);
  EXPECT_NE(nogroup.error().message.find("NOGROUP"), std::string::npos) << nogroup.error().message;
}

INSTANTIATE_TEST_SUITE_P(Both, BrokerTest, ::testing::Values(Kind::kMemory, Kind::kRedis),
                         [](const auto& param_info) {
                           return param_info.param == Kind::kMemory ? "Memory" : "Redis";
                         });

TEST(RedisBrokerTest, RestartWithAppendFsyncAlwaysLosesNoAcknowledgedPublish) {
  TELEMESH_REQUIRE_REDIS();
  RedisServerOptions aof;
  aof.append_only = true;
  RedisServer server(aof);
  ASSERT_TRUE(server.ok()) << server.error();
  RedisBrokerOptions options;
  options.redis.reconnect_attempts = 40;
  options.redis.reconnect_delay_ms = 50;
  options.redis.reconnect_max_delay_ms = 200;
  auto broker = RedisBroker::Connect(server.url(), options);
  ASSERT_TRUE(broker) << broker.error().ToString();
  ASSERT_TRUE((*broker)->EnsureGroup("scans:7", "segment"));
  std::vector<std::string> acknowledged;
  for (int i = 0; i < 100; ++i)
    acknowledged.push_back(*(*broker)->Publish("scans:7", Bytes("a"), 0));
  // kill -9: no shutdown save; only what the append-only file fsynced survives.
  server.Kill();
  // Publishing while the server is down waits in the reconnect and then succeeds. (The server is
  // restarted from this thread: it dies with the thread that started it.)
  std::vector<Expected<std::string>> during;
  std::thread publish([&] {
    for (int i = 0; i < 100; ++i) during.push_back((*broker)->Publish("scans:7", Bytes("b"), 0));
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  server.Start();
  publish.join();
  ASSERT_TRUE(server.ok()) << server.error();
  for (auto& id : during) {
    ASSERT_TRUE(id) << id.error().ToString();
    acknowledged.push_back(*id);
  }
  EXPECT_GE((*broker)->reconnects(), 1u);
  std::set<std::string> read;
  const std::vector<std::string> streams = {"scans:7"};
  for (;;) {
    auto got = (*broker)->Read("segment", "w", streams, 64, 0);
    ASSERT_TRUE(got) << got.error().ToString();
    if (got->empty()) break;
    for (const auto& e : *got) read.insert(e.id);
  }
  for (const std::string& id : acknowledged) EXPECT_TRUE(read.count(id)) << id;
  EXPECT_EQ(read.size(), acknowledged.size());
}

TEST(RedisBrokerTest, PasswordAndAclUserWorkAndAWrongPasswordSaysSo) {
  TELEMESH_REQUIRE_REDIS();
  RedisServerOptions auth;
  auth.password = "s3cret";
  auth.acl_user = "fleet";
  auth.acl_password = "pw-2";
  RedisServer server(auth);
  ASSERT_TRUE(server.ok()) << server.error();
  const std::string host = "127.0.0.1:" + std::to_string(server.port());
  auto with_password = RedisBroker::Connect("redis://:s3cret@" + host);
  ASSERT_TRUE(with_password) << with_password.error().ToString();
  EXPECT_TRUE((*with_password)->Publish("s", Bytes("x"), 0));
  auto with_user = RedisBroker::Connect("redis://fleet:pw-2@" + host + "/0");
  ASSERT_TRUE(with_user) << with_user.error().ToString();
  EXPECT_TRUE((*with_user)->Publish("s", Bytes("y"), 0));

  auto wrong = RedisBroker::Connect("redis://:nope@" + host);
  ASSERT_FALSE(wrong);
  const std::string& message = wrong.error().message;
  EXPECT_NE(message.find(host), std::string::npos) << message;
  EXPECT_NE(message.find("AUTH"), std::string::npos) << message;
  EXPECT_EQ(message.find("nope"), std::string::npos) << "the password leaked: " << message;

  auto wrong_user = RedisBroker::Connect("redis://fleet:nope@" + host);
  ASSERT_FALSE(wrong_user);
  EXPECT_NE(wrong_user.error().message.find("WRONGPASS"), std::string::npos)
      << wrong_user.error().message;

  auto none = RedisBroker::Connect("redis://" + host);
  ASSERT_FALSE(none);  // PING without AUTH: NOAUTH
  EXPECT_NE(none.error().message.find("NOAUTH"), std::string::npos) << none.error().message;
}

TEST(RedisBrokerTest, AnUnreachableServerIsAnErrorNamingTheUrl) {
  TELEMESH_REQUIRE_REDIS();
  int port = 0;
  {
    RedisServer server;  // a port that was free; the server is gone after this block
    ASSERT_TRUE(server.ok()) << server.error();
    port = server.port();
  }
  RedisBrokerOptions options;
  options.redis.reconnect_attempts = 2;
  options.redis.reconnect_delay_ms = 10;
  const std::string url = "redis://127.0.0.1:" + std::to_string(port);
  auto broker = RedisBroker::Connect(url, options);
  ASSERT_FALSE(broker);
  EXPECT_NE(broker.error().message.find(url), std::string::npos) << broker.error().message;
  EXPECT_NE(broker.error().message.find("2 attempts"), std::string::npos) << broker.error().message;
  auto bad = RedisBroker::Connect("redis://127.0.0.1:port");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("'port'"), std::string::npos) << bad.error().message;
}

}  // namespace
}  // namespace telemesh::fleet
