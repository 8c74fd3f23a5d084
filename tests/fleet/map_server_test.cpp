// The fleet's map server: a map built by one simulated robot in a SQLite store, served through
// the server's own relay. A viewer joining late gets a snapshot holding every node's stored view
// (bytes unchanged) and the robots' state, then a delta when one node gets a newer view; the HTTP
// region queries answer what the store holds and refuse a wrong token.
#include "telemesh/fleet/map_server.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <climits>
#include <cstring>
#include <map>
#include <thread>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "support/test_data.hpp"
#include "telemesh/codec/map_node.hpp"
#include "telemesh/codec/messages.hpp"
#include "telemesh/fleet/run.hpp"
#include "telemesh/fleet/workers.hpp"
#include "telemesh/storage/map_store.hpp"
#include "telemesh/transport/client.hpp"

namespace telemesh::fleet {
namespace {

using namespace std::chrono_literals;
using Bytes = std::vector<std::uint8_t>;
using Key = std::pair<std::int32_t, std::int32_t>;

// What a viewer holds of the map stream: each node's view bytes, the robots, the snapshots.
struct ViewerMap {
  std::map<Key, Bytes> nodes;
  std::vector<codec::FleetRobotState> robots;
  int infos_map = 0, snapshot_starts = 0, snapshot_messages = 0, deltas = 0;
  std::vector<Key> delta_keys;

  void Apply(const transport::Message& m) {
    const auto& h = m.header;
    if (h.type == codec::MessageType::kStreamInfo) {
      auto info = codec::ParseStreamInfo(m.payload());
      ASSERT_TRUE(info) << info.error().message;
      if (info->kind == "map") ++infos_map;
      return;
    }
    if (h.type != codec::MessageType::kMapUpdate) return;
    const bool snapshot = (h.flags & codec::kFlagSnapshot) != 0;
    if (snapshot && (h.flags & codec::kFlagKeyframe)) {
      nodes.clear();
      ++snapshot_starts;
    }
    if (snapshot) ++snapshot_messages;
    const std::uint32_t magic = codec::FleetPayloadMagic(m.payload());
    if (magic == codec::kFleetRobotsMagic) {
      ASSERT_TRUE(codec::ParseFleetRobots(m.payload(), robots));
      return;
    }
    ASSERT_EQ(magic, codec::kMapNodeMagic);
    codec::MapNode node;
    ASSERT_TRUE(codec::DecodeMapNode(m.payload(), node));
    const Key k{node.ix, node.iy};
    auto it = nodes.find(k);
    if (it != nodes.end()) {
      EXPECT_GT(ViewVersion(m.payload()), ViewVersion(it->second));
    }
    nodes[k].assign(m.payload().begin(), m.payload().end());
    if (!snapshot) {
      ++deltas;
      delta_keys.push_back(k);
    }
  }

  // Receives until the relay has sent nothing but stats for `quiet`.
  void Drain(transport::Client& c, std::chrono::milliseconds quiet,
             std::chrono::milliseconds limit = 30s) {
    const auto end = std::chrono::steady_clock::now() + limit;
    auto last = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - last < quiet &&
           std::chrono::steady_clock::now() < end) {
      auto m = c.Receive(50ms);
      ASSERT_TRUE(m) << m.error().message;
      if (!*m || (*m)->header.type == codec::MessageType::kStats) continue;
      Apply(**m);
      // Robot states come 5 times a second: only node messages count as traffic.
      if ((*m)->header.type != codec::MessageType::kMapUpdate ||
          codec::FleetPayloadMagic((*m)->payload()) == codec::kMapNodeMagic)
        last = std::chrono::steady_clock::now();
    }
  }
};

std::unique_ptr<transport::Client> Viewer(std::uint16_t port, const std::string& token) {
  codec::Hello hello;
  hello.role = codec::Role::kViewer;
  hello.token = token;
  hello.name = "test viewer";
  auto c =
      transport::Client::Connect(fmt::format("ws://127.0.0.1:{}/room/fleet", port), hello, 10s);
  EXPECT_TRUE(c) << c.error().message;
  return c ? std::move(*c) : nullptr;
}

// A plain HTTP/1.1 GET on 127.0.0.1: the status and the body.
std::pair<int, std::string> HttpGet(std::uint16_t port, const std::string& target) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return {0, ""};
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return {0, ""};
  }
  const std::string req = "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  std::string res;
  char buf[4096];
  for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;)
    res.append(buf, static_cast<std::size_t>(n));
  ::close(fd);
  const std::size_t body = res.find("\r\n\r\n");
  if (res.size() < 12 || body == std::string::npos) return {0, res};
  return {std::atoi(res.substr(9, 3).c_str()), res.substr(body + 4)};
}

TEST(MapServer, LateViewerGetsEveryNodeThenDeltasAndRegionQueriesAnswer) {
  testing::ScratchDir dir;
  const std::string db = (dir.path() / "map.db").string();
  {
    FleetRunConfig c;
    c.sources = {"sim://fleet?robots=1&robot=0&camera_hz=5"};
    c.source_options.pace = 0;
    c.source_options.frames = 4;
    c.store = db;
    const Parallel pool(2);
    auto stats = RunFleet(c, pool);
    ASSERT_TRUE(stats) << stats.error().ToString();
    ASSERT_GT(stats->nodes, 3u);
  }
  auto store = storage::OpenMapStore(db);
  ASSERT_TRUE(store) << store.error().message;
  std::map<Key, storage::NodeRecord> want;
  {
    auto list = (*store)->List(INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX);
    ASSERT_TRUE(list);
    for (const auto& v : *list) {
      auto r = (*store)->Get(v.ix, v.iy);
      ASSERT_TRUE(r);
      if (ViewVersion(r->view) > 0) want[{v.ix, v.iy}] = std::move(*r);
    }
  }
  ASSERT_GT(want.size(), 3u);

  MapServerConfig mc;
  mc.store = db;
  mc.token = "map-token";
  auto server = MapServer::Start(mc);
  ASSERT_TRUE(server) << server.error().message;
  MapServer& s = **server;
  EXPECT_EQ(s.viewer_url(),
            fmt::format("http://127.0.0.1:{}/?room=fleet&token=map-token&mode=map", s.port()));
  // The server has read the store before the viewer comes: the viewer joins late.
  ASSERT_TRUE(s.Flush(20s)) << s.error();
  EXPECT_EQ(s.counters().nodes, want.size());

  auto viewer = Viewer(s.port(), "map-token");
  ASSERT_TRUE(viewer);
  ViewerMap got;
  got.Drain(*viewer, 1500ms);
  EXPECT_EQ(got.infos_map, 1);
  EXPECT_EQ(got.snapshot_starts, 1);
  EXPECT_EQ(got.snapshot_messages, static_cast<int>(want.size()) + 1);  // + the robots
  EXPECT_EQ(got.deltas, 0);
  ASSERT_EQ(got.nodes.size(), want.size());
  for (const auto& [k, r] : want) EXPECT_EQ(got.nodes[k], r.view) << k.first << "_" << k.second;
  ASSERT_EQ(got.robots.size(), 1u);
  EXPECT_EQ(got.robots[0].robot, 0u);

  // One node re-applied with a newer view (its node_version one more, as a worker writes it).
  const auto& [key, old] = *std::next(want.begin(), static_cast<long>(want.size() / 2));
  Bytes newer = old.view;
  const std::uint64_t v = old.version + 1;
  std::memcpy(newer.data() + 24, &v, 8);
  auto applied = (*store)->Apply(key.first, key.second, "7:1", old.version, old.state, newer);
  ASSERT_TRUE(applied);
  ASSERT_EQ(*applied, storage::ApplyResult::kApplied);
  // And one node updated without a new view: nothing to send for it.
  const auto& [key2, old2] = *want.begin();
  ASSERT_TRUE((*store)->Apply(key2.first, key2.second, "7:2", old2.version, old2.state, old2.view));
  ASSERT_TRUE(s.Flush(10s)) << s.error();
  got.Drain(*viewer, 1000ms);
  ASSERT_EQ(got.deltas, 1);
  EXPECT_EQ(got.delta_keys[0], key);
  EXPECT_EQ(got.nodes[key], newer);
  EXPECT_EQ(got.snapshot_starts, 1);

  // Region queries.
  const std::uint16_t port = s.port();
  const Key lo = want.begin()->first;
  auto [status, body] = HttpGet(port, fmt::format("/fleet/nodes?min_ix={}&min_iy={}&max_ix={}&"
                                                  "max_iy={}&token=map-token",
                                                  lo.first, lo.second, lo.first + 1, INT32_MAX));
  ASSERT_EQ(status, 200) << body;
  auto region = (*store)->List(lo.first, lo.second, lo.first + 1, INT32_MAX);
  ASSERT_TRUE(region);
  const auto doc = nlohmann::json::parse(body);
  ASSERT_EQ(doc.size(), region->size());
  ASSERT_GT(doc.size(), 0u);
  for (std::size_t i = 0; i < doc.size(); ++i) {
    EXPECT_EQ(doc[i]["ix"], (*region)[i].ix);
    EXPECT_EQ(doc[i]["iy"], (*region)[i].iy);
    EXPECT_EQ(doc[i]["version"], (*region)[i].version);
  }
  {
    auto [all_status, all] = HttpGet(port, "/fleet/nodes?token=map-token");
    ASSERT_EQ(all_status, 200);
    EXPECT_EQ(nlohmann::json::parse(all).size(), want.size());
  }
  auto [node_status, node_body] =
      HttpGet(port, fmt::format("/fleet/node/{}_{}?token=map-token", key.first, key.second));
  ASSERT_EQ(node_status, 200);
  EXPECT_EQ(Bytes(node_body.begin(), node_body.end()), newer);
  auto [robots_status, robots_body] = HttpGet(port, "/fleet/robots?token=map-token");
  ASSERT_EQ(robots_status, 200);
  const auto robots = nlohmann::json::parse(robots_body);
  ASSERT_EQ(robots.size(), 1u);
  EXPECT_EQ(robots[0]["robot"], 0);
  EXPECT_DOUBLE_EQ(robots[0]["x"].get<double>(), got.robots[0].x);

  EXPECT_EQ(HttpGet(port, "/fleet/nodes?token=wrong").first, 401);
  EXPECT_EQ(HttpGet(port, "/fleet/nodes").first, 401);
  EXPECT_EQ(HttpGet(port, "/fleet/robots?token=map-tokem").first, 401);
  auto [bad_status, bad_body] = HttpGet(port, "/fleet/nodes?min_ix=x1&token=map-token");
  EXPECT_EQ(bad_status, 400);
  EXPECT_EQ(bad_body, "min_ix: 'x1' is not a 32-bit integer\n");
  EXPECT_EQ(HttpGet(port, "/fleet/node/1-2?token=map-token").first, 400);
  EXPECT_EQ(HttpGet(port, "/fleet/node/100000_100000?token=map-token").first, 404);
  EXPECT_EQ(HttpGet(port, "/fleet/other?token=map-token").first, 404);
  // A wrong token is refused on the map stream too.
  codec::Hello hello;
  hello.role = codec::Role::kViewer;
  hello.token = "wrong";
  EXPECT_FALSE(
      transport::Client::Connect(fmt::format("ws://127.0.0.1:{}/room/fleet", port), hello, 5s));
  EXPECT_TRUE(s.error().empty()) << s.error();
}

TEST(MapServer, StartNamesWhatItRefuses) {
  MapServerConfig mc;
  mc.room = "../x";
  mc.store = "x.db";
  auto bad_room = MapServer::Start(mc);
  ASSERT_FALSE(bad_room);
  EXPECT_EQ(bad_room.error().message,
            "map server: room '../x' is not 1-64 characters of A-Z a-z 0-9 _ . -");
  mc.room = "fleet";
  mc.store = "";
  auto no_store = MapServer::Start(mc);
  ASSERT_FALSE(no_store);
  EXPECT_EQ(no_store.error().message, "map server: no map store given");
}

}  // namespace
}  // namespace telemesh::fleet
