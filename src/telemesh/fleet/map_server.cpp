#include "telemesh/fleet/map_server.hpp"

#include <algorithm>
#include <charconv>
#include <climits>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/codec/map_node.hpp"
#include "telemesh/codec/messages.hpp"
#include "telemesh/fleet/workers.hpp"
#include "telemesh/storage/map_store.hpp"
#include "telemesh/transport/client.hpp"
#include "telemesh/transport/clock.hpp"
#include "telemesh/transport/relay.hpp"

namespace telemesh::fleet {
namespace {

using Clock = std::chrono::steady_clock;
using Bytes = std::vector<std::uint8_t>;
using Key = std::pair<std::int32_t, std::int32_t>;

constexpr std::uint32_t kMapStream = 1;
constexpr const char* kHttpPrefix = "/fleet/";

std::string RandomToken() {
  std::random_device rd;
  std::string t;
  const char* digits = "0123456789abcdef";
  for (int i = 0; i < 24; ++i) t += digits[rd() % 16];
  return t;
}

// One query parameter as an int32; `fallback` when absent. An error names the key and value.
Expected<std::int32_t> QueryInt(std::string_view query, std::string_view key,
                                std::int32_t fallback) {
  for (std::size_t start = 0; start <= query.size();) {
    const std::size_t end = std::min(query.find('&', start), query.size());
    const std::string_view item = query.substr(start, end - start);
    const std::size_t eq = item.find('=');
    if (eq != std::string_view::npos && item.substr(0, eq) == key) {
      const std::string_view text = item.substr(eq + 1);
      std::int32_t v = 0;
      const auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
      if (ec != std::errc() || p != text.data() + text.size() || text.empty())
        return MakeError(ErrorCode::kInvalidArgument,
                         fmt::format("{}: '{}' is not a 32-bit integer", key, text));
      return v;
    }
    start = end + 1;
  }
  return fallback;
}

transport::HttpReply Text(int status, std::string body) {
  return {status, "text/plain", std::move(body) + "\n"};
}

}  // namespace

struct MapServer::Impl {
  MapServerConfig config;
  std::unique_ptr<storage::MapStore> store;       // the polling thread's
  std::unique_ptr<storage::MapStore> http_store;  // the relay's HTTP thread's
  std::unique_ptr<transport::Relay> relay;
  std::unique_ptr<transport::Client> client;
  std::string viewer_url, token;
  std::uint32_t sender_id = 0;

  mutable std::mutex mu;  // guards everything below
  std::condition_variable wake;
  bool stop = false;
  bool snapshot_wanted = false;
  bool caught_up = false;  // the last poll left nothing unread
  std::string error, store_error;
  MapServerCounters counters;

  // Polling thread only: what viewers in step hold, per node (its view version and bytes).
  struct SentNode {
    std::uint64_t version = 0;
    Bytes view;
    Clock::time_point sent_at{};
  };
  std::map<Key, SentNode> sent;
  std::set<Key> dirty;  // changed in the store, not read yet
  std::deque<Key> dirty_order;
  std::map<Key, Clock::time_point> deferred;  // changed again too soon after a send: when due
  std::uint64_t change_seq = 0;
  std::uint64_t map_sequence = 0;
  Clock::time_point next_robots{};

  std::thread poller, receiver;

  void Run();
  void Receive();
  bool Poll();
  void SendRobots(std::uint16_t flags);
  void SendSnapshot();
  bool SendMessage(codec::MessageType type, std::uint16_t flags, const Bytes& payload);
  void SetStoreError(const Error& e);
  std::optional<transport::HttpReply> Http(std::string_view path, std::string_view query);
};

bool MapServer::Impl::SendMessage(codec::MessageType type, std::uint16_t flags,
                                  const Bytes& payload) {
  codec::MessageHeader h{.type = type,
                         .flags = flags,
                         .stream_id = kMapStream,
                         .sender_id = sender_id,
                         .sequence = type == codec::MessageType::kMapUpdate ? map_sequence++ : 0,
                         .capture_time_ns = transport::NowNs()};
  auto bytes = std::make_shared<Bytes>();
  codec::AppendMessage(h, payload, *bytes);
  // Map updates must not be lost: wait (on this thread, never the store's writers) while the
  // connection's queue is more than half full.
  const std::size_t room = 4u << 20;
  while (client->queued_bytes() + bytes->size() > room && client->queued_bytes() > 0) {
    {
      std::lock_guard lock(mu);
      if (stop || !error.empty()) return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const std::size_t n = bytes->size();
  if (!client->Send(std::move(bytes))) {
    std::lock_guard lock(mu);
    if (error.empty()) error = "the connection to the relay refused a message (closed or full)";
    return false;
  }
  std::lock_guard lock(mu);
  ++counters.messages;
  counters.bytes += n;
  return true;
}

void MapServer::Impl::SetStoreError(const Error& e) {
  std::lock_guard lock(mu);
  store_error = "map store " + config.store + ": " + e.message;
}

// The robots' latest states (each a one-robot TMFR the robot client stored) as one TMFR.
void MapServer::Impl::SendRobots(std::uint16_t flags) {
  auto records = store->Robots();
  if (!records) return SetStoreError(records.error());
  std::vector<codec::FleetRobotState> all, one;
  for (const storage::RobotRecord& r : *records) {
    if (!codec::ParseFleetRobots(r.state, one)) continue;  // not a state this server knows
    all.insert(all.end(), one.begin(), one.end());
  }
  if (all.empty() && flags == 0) return;
  Bytes payload;
  if (!codec::WriteFleetRobots(all, payload)) return;
  if (SendMessage(codec::MessageType::kMapUpdate, flags, payload)) {
    std::lock_guard lock(mu);
    ++counters.robot_states;
  }
}

// Every node viewers in step hold, then the robots: the first message flagged snapshot +
// keyframe (the page clears its map on a node that carries them), the others snapshot.
void MapServer::Impl::SendSnapshot() {
  bool first = true;
  std::uint64_t n = 0;
  for (const auto& [key, s] : sent) {
    const std::uint16_t flags = codec::kFlagSnapshot | (first ? codec::kFlagKeyframe : 0);
    if (!SendMessage(codec::MessageType::kMapUpdate, flags, s.view)) return;
    first = false;
    ++n;
  }
  SendRobots(codec::kFlagSnapshot | (first ? codec::kFlagKeyframe : 0));
  std::lock_guard lock(mu);
  ++counters.snapshots;
  counters.snapshot_nodes += n;
}

// One poll: the store's changes join the dirty list; at most max_nodes_per_poll of them are read
// and sent when their view is newer than the one sent. True when the dirty list is empty.
bool MapServer::Impl::Poll() {
  auto changes = store->ChangesSince(change_seq);
  if (!changes) {
    SetStoreError(changes.error());
    return false;
  }
  for (const storage::NodeVersion& v : changes->nodes) {
    const Key k{v.ix, v.iy};
    if (dirty.insert(k).second) dirty_order.push_back(k);
  }
  change_seq = std::max(change_seq, changes->seq);
  const auto now = Clock::now();
  for (auto it = deferred.begin(); it != deferred.end();) {
    if (it->second > now) {
      ++it;
      continue;
    }
    if (dirty.insert(it->first).second) dirty_order.push_back(it->first);
    it = deferred.erase(it);
  }
  std::size_t read = 0;
  while (!dirty_order.empty() && read < config.max_nodes_per_poll) {
    const Key k = dirty_order.front();
    if (auto it = sent.find(k); it != sent.end() && !deferred.contains(k) &&
                                now - it->second.sent_at < config.min_node_interval) {
      deferred[k] = it->second.sent_at + config.min_node_interval;
      dirty_order.pop_front();
      dirty.erase(k);
      continue;
    }
    if (deferred.contains(k)) {  // read when due
      dirty_order.pop_front();
      dirty.erase(k);
      continue;
    }
    auto record = store->Get(k.first, k.second);
    if (!record) {
      SetStoreError(record.error());
      return false;
    }
    dirty_order.pop_front();
    dirty.erase(k);
    ++read;
    const std::uint64_t version = ViewVersion(record->view);
    if (version == 0) continue;  // no view yet (the sending policy held it back)
    auto it = sent.find(k);
    if (it != sent.end() && it->second.version >= version) continue;
    SentNode& s = sent[k];
    s.version = version;
    s.view = std::move(record->view);
    s.sent_at = now;
    if (!SendMessage(codec::MessageType::kMapUpdate, 0, s.view)) return false;
    std::lock_guard lock(mu);
    ++counters.node_updates;
    counters.nodes = sent.size();
  }
  {
    std::lock_guard lock(mu);
    store_error.clear();
    ++counters.polls;
    caught_up = dirty_order.empty() && deferred.empty();
  }
  wake.notify_all();
  return dirty_order.empty() && deferred.empty();
}

void MapServer::Impl::Run() {
  codec::StreamInfo info;
  info.stream_id = kMapStream;
  info.kind = "map";
  SendMessage(codec::MessageType::kStreamInfo, 0, codec::ToPayload(info));
  const auto robots_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::clamp(config.robots_hz, 0.1, 100.0)));
  Clock::time_point next_poll = Clock::now();
  for (;;) {
    bool snapshot = false;
    {
      std::unique_lock lock(mu);
      wake.wait_until(lock, std::min(next_poll, next_robots),
                      [&] { return stop || snapshot_wanted; });
      if (stop) return;
      snapshot = snapshot_wanted;
      snapshot_wanted = false;
    }
    const auto now = Clock::now();
    // Deltas first, then (when asked) the snapshot, which then includes them.
    if (now >= next_poll) {
      Poll();
      next_poll = now + config.poll_period;
    }
    if (snapshot) SendSnapshot();
    if (now >= next_robots) {
      SendRobots(0);
      next_robots = now + robots_period;
    }
  }
}

void MapServer::Impl::Receive() {
  for (;;) {
    {
      std::lock_guard lock(mu);
      if (stop) return;
    }
    auto m = client->Receive(std::chrono::milliseconds(100));
    if (!m) {
      std::lock_guard lock(mu);
      if (!stop && error.empty()) error = m.error().message;
      return;
    }
    if (!*m) continue;
    const transport::Message& msg = **m;
    if (msg.header.type != codec::MessageType::kControl) continue;
    auto c = codec::ParseControl(msg.payload());
    if (!c || c->action != "keyframe") continue;
    std::lock_guard lock(mu);
    snapshot_wanted = true;
    wake.notify_all();
  }
}

std::optional<transport::HttpReply> MapServer::Impl::Http(std::string_view path,
                                                          std::string_view query) {
  {
    std::lock_guard lock(mu);
    ++counters.http_requests;
  }
  storage::MapStore& s = *http_store;
  if (path == "/fleet/nodes") {
    std::int32_t b[4];
    const char* keys[4] = {"min_ix", "min_iy", "max_ix", "max_iy"};
    for (int i = 0; i < 4; ++i) {
      auto v = QueryInt(query, keys[i], i < 2 ? INT32_MIN : INT32_MAX);
      if (!v) return Text(400, v.error().message);
      b[i] = *v;
    }
    auto list = s.List(b[0], b[1], b[2], b[3]);
    if (!list) return Text(500, list.error().message);
    nlohmann::json out = nlohmann::json::array();
    for (const storage::NodeVersion& v : *list)
      out.push_back({{"ix", v.ix}, {"iy", v.iy}, {"version", v.version}});
    return transport::HttpReply{200, "application/json", out.dump()};
  }
  if (path.rfind("/fleet/node/", 0) == 0) {
    const std::string_view name = path.substr(12);
    const std::size_t us = name.find('_');
    std::int32_t ix = 0, iy = 0;
    const auto parse = [](std::string_view t, std::int32_t& v) {
      const auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
      return !t.empty() && ec == std::errc() && p == t.data() + t.size();
    };
    if (us == std::string_view::npos || !parse(name.substr(0, us), ix) ||
        !parse(name.substr(us + 1), iy))
      return Text(400, fmt::format("node: '{}' is not IX_IY", name));
    auto r = s.Get(ix, iy);
    if (!r) return Text(500, r.error().message);
    if (r->view.empty()) return Text(404, fmt::format("node {}_{}: no view", ix, iy));
    return transport::HttpReply{200, "application/octet-stream",
                                std::string(r->view.begin(), r->view.end())};
  }
  if (path == "/fleet/robots") {
    auto records = s.Robots();
    if (!records) return Text(500, records.error().message);
    nlohmann::json out = nlohmann::json::array();
    std::vector<codec::FleetRobotState> one;
    for (const storage::RobotRecord& r : *records) {
      if (!codec::ParseFleetRobots(r.state, one)) continue;
      for (const codec::FleetRobotState& x : one)
        out.push_back({{"robot", x.robot},
                       {"t_s", x.t_s},
                       {"x", x.x},
                       {"y", x.y},
                       {"z", x.z},
                       {"yaw_rad", x.yaw_rad}});
    }
    return transport::HttpReply{200, "application/json", out.dump()};
  }
  return std::nullopt;
}

Expected<std::unique_ptr<MapServer>> MapServer::Start(const MapServerConfig& config) {
  if (!codec::IsValidRoomName(config.room)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("map server: room '{}' is not 1-64 characters of A-Z a-z "
                                 "0-9 _ . -",
                                 config.room));
  }
  if (config.store.empty())
    return MakeError(ErrorCode::kInvalidArgument, "map server: no map store given");
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  impl->config.max_nodes_per_poll = std::max<std::size_t>(1, config.max_nodes_per_poll);
  TELEMESH_ASSIGN_OR_RETURN(impl->store, storage::OpenMapStore(config.store));
  std::string url = config.relay_url;
  Impl* p = impl.get();
  if (url.empty()) {
    TELEMESH_ASSIGN_OR_RETURN(impl->http_store, storage::OpenMapStore(config.store));
    impl->token = config.token.empty() ? RandomToken() : config.token;
    transport::RelayConfig rc;
    rc.port = config.port;
    rc.room_tokens[config.room] = {impl->token, impl->token};
    rc.default_tokens = {RandomToken(), RandomToken()};  // no other room is open
    rc.web_root = config.web_root;
    rc.http_prefix = kHttpPrefix;
    rc.http_room = config.room;
    rc.http_handler = [p](std::string_view path, std::string_view query) {
      return p->Http(path, query);
    };
    TELEMESH_ASSIGN_OR_RETURN(impl->relay, transport::Relay::Start(rc));
    const std::uint16_t port = impl->relay->port();
    url = fmt::format("ws://127.0.0.1:{}/room/{}", port, config.room);
    impl->viewer_url = fmt::format("http://127.0.0.1:{}/?room={}&token={}&mode=map", port,
                                   config.room, impl->token);
  } else {
    TELEMESH_ASSIGN_OR_RETURN(const auto parsed, transport::ParseRelayUrl(url));
    impl->token = config.token.empty() ? parsed.token : config.token;
    const auto q = url.find('?');
    impl->viewer_url = q == std::string::npos ? url : url.substr(0, q);
  }
  codec::Hello hello;
  hello.role = codec::Role::kPublisher;
  hello.token = impl->token;
  hello.name = "fleet map";
  TELEMESH_ASSIGN_OR_RETURN(impl->client,
                            transport::Client::Connect(url, hello, config.connect_timeout));
  impl->sender_id = impl->client->client_id();
  impl->poller = std::thread([p] { p->Run(); });
  impl->receiver = std::thread([p] { p->Receive(); });
  return std::unique_ptr<MapServer>(new MapServer(std::move(impl)));
}

MapServer::MapServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

MapServer::~MapServer() {
  {
    std::lock_guard lock(impl_->mu);
    impl_->stop = true;
  }
  impl_->wake.notify_all();
  if (impl_->poller.joinable()) impl_->poller.join();
  if (impl_->receiver.joinable()) impl_->receiver.join();
  impl_->client->Close("map server stopped");
  if (impl_->relay) impl_->relay->Stop();
}

bool MapServer::Flush(std::chrono::milliseconds timeout) {
  Impl& m = *impl_;
  const auto deadline = Clock::now() + timeout;
  std::unique_lock lock(m.mu);
  // Two more polls: the second starts after this call, so it sees every change made before it.
  const std::uint64_t target = m.counters.polls + 2;
  const bool done = m.wake.wait_until(lock, deadline, [&] {
    return m.stop || !m.error.empty() || (m.counters.polls >= target && m.caught_up);
  });
  lock.unlock();
  while (done && m.client->queued_bytes() > 0 && Clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  return done && m.client->queued_bytes() == 0 && error().empty();
}

std::string MapServer::viewer_url() const { return impl_->viewer_url; }
std::uint16_t MapServer::port() const { return impl_->relay ? impl_->relay->port() : 0; }
std::string MapServer::token() const { return impl_->token; }
MapServerCounters MapServer::counters() const {
  std::lock_guard lock(impl_->mu);
  return impl_->counters;
}
std::string MapServer::error() const {
  std::lock_guard lock(impl_->mu);
  return impl_->error.empty() ? impl_->store_error : impl_->error;
}

}  // namespace telemesh::fleet
