// The relay and its client over real loopback sockets (docs/relay.md). Every test is bounded: the
// relay stops by itself (RelayConfig::duration) and every wait has a deadline.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/codec/messages.hpp"
#include "telemesh/transport/client.hpp"
#include "telemesh/transport/clock.hpp"
#include "telemesh/transport/recording.hpp"
#include "telemesh/transport/relay.hpp"

namespace telemesh::transport {
namespace {

using namespace std::chrono_literals;
using codec::MessageType;
using Clock = std::chrono::steady_clock;

RelayConfig TestConfig() {
  RelayConfig c;
  c.duration = 30s;  // a hung test ends with the relay
  c.stats_interval = 200ms;
  return c;
}

std::unique_ptr<Relay> StartRelay(const RelayConfig& c) {
  auto relay = Relay::Start(c);
  EXPECT_TRUE(relay.has_value()) << (relay ? "" : relay.error().message);
  return relay ? std::move(*relay) : nullptr;
}

std::string Url(const std::string& scheme, const Relay& r, const std::string& room = "studio") {
  return scheme + "://127.0.0.1:" + std::to_string(r.port()) + "/room/" + room;
}

codec::Hello MakeHello(codec::Role role, std::string name, std::string token = "") {
  codec::Hello h;
  h.role = role;
  h.name = std::move(name);
  h.token = std::move(token);
  return h;
}

std::unique_ptr<Client> MustConnect(const std::string& url, const codec::Hello& hello,
                                    const ClientOptions& options = {}) {
  auto c = Client::Connect(url, hello, 5s, options);
  EXPECT_TRUE(c.has_value()) << (c ? "" : c.error().message);
  return c ? std::move(*c) : nullptr;
}

std::shared_ptr<const std::vector<std::uint8_t>> StreamInfoMsg(const Client& c,
                                                               std::uint32_t stream,
                                                               std::uint32_t tier = 0) {
  codec::StreamInfo info;
  info.stream_id = stream;
  info.geometry = "test";
  info.appearance = "none";
  info.tier = tier;
  codec::MessageHeader h;
  h.stream_id = stream;
  h.sender_id = c.client_id();
  return std::make_shared<const std::vector<std::uint8_t>>(
      codec::MakeJsonMessage(MessageType::kStreamInfo, info, h));
}

// A mesh frame whose payload repeats (sender, sequence) so a viewer can check it arrived whole.
std::shared_ptr<const std::vector<std::uint8_t>> Frame(std::uint32_t sender, std::uint32_t stream,
                                                       std::uint64_t seq, std::size_t size,
                                                       bool keyframe,
                                                       std::int64_t capture_ns = NowNs()) {
  codec::MessageHeader h;
  h.type = MessageType::kMeshFrame;
  h.flags = keyframe ? codec::kFlagKeyframe : 0;
  h.stream_id = stream;
  h.sender_id = sender;
  h.sequence = seq;
  h.capture_time_ns = capture_ns;
  std::vector<std::uint8_t> payload(size);
  for (std::size_t i = 0; i < size; ++i)
    payload[i] = static_cast<std::uint8_t>(sender * 31 + seq + i);
  std::vector<std::uint8_t> out;
  codec::AppendMessage(h, payload, out);
  return std::make_shared<const std::vector<std::uint8_t>>(std::move(out));
}

bool PayloadIsIntact(const Message& m) {
  const auto p = m.payload();
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p[i] != static_cast<std::uint8_t>(m.header.sender_id * 31 + m.header.sequence + i))
      return false;
  return true;
}

// Waits for the first message of `type` (others are skipped); nullopt at the deadline or error.
std::optional<Message> ReceiveType(Client& c, MessageType type, std::chrono::milliseconds within) {
  const auto end = Clock::now() + within;
  while (Clock::now() < end) {
    auto m = c.Receive(50ms);
    if (!m) return std::nullopt;
    if (*m && (*m)->header.type == type) return std::move(**m);
  }
  return std::nullopt;
}

// The error that ends a connection (or "" when it stays open past the deadline).
std::string ReceiveError(Client& c, std::chrono::milliseconds within) {
  const auto end = Clock::now() + within;
  while (Clock::now() < end) {
    auto m = c.Receive(50ms);
    if (!m) return m.error().message;
  }
  return "";
}

// A plain socket to the relay, for what the client library never does (half messages, HTTP).
int RawConnect(std::uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval tv{3, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

void RawSend(int fd, std::span<const std::uint8_t> bytes) {
  ASSERT_EQ(::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL),
            static_cast<ssize_t>(bytes.size()));
}

std::string RawReadAll(int fd) {
  std::string out;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

std::string HttpGet(std::uint16_t port, const std::string& target) {
  const int fd = RawConnect(port);
  if (fd < 0) return "";
  const std::string req = "GET " + target + " HTTP/1.1\r\nHost: localhost\r\n\r\n";
  RawSend(fd, std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(req.data()),
                                            req.size()));
  std::string res = RawReadAll(fd);
  ::close(fd);
  return res;
}

int HttpStatus(const std::string& response) {
  return response.size() > 12 ? std::atoi(response.substr(9, 3).c_str()) : 0;
}

// Collects a viewer's mesh frames per sender until each of `senders` has `count` or the deadline.
struct Collected {
  std::map<std::uint32_t, std::vector<Message>> frames;
  std::map<std::uint32_t, int>
      infos_before_frames;  // StreamInfo seen before the sender's first frame
  std::vector<std::int64_t> receive_ns;
  std::string error;
};

Collected Collect(Client& c, const std::vector<std::uint32_t>& senders, std::size_t count,
                  std::chrono::milliseconds within) {
  Collected out;
  const auto end = Clock::now() + within;
  auto done = [&] {
    return std::all_of(senders.begin(), senders.end(),
                       [&](std::uint32_t s) { return out.frames[s].size() >= count; });
  };
  while (!done() && Clock::now() < end) {
    auto m = c.Receive(50ms);
    if (!m) {
      out.error = m.error().message;
      break;
    }
    if (!*m) continue;
    const Message& msg = **m;
    if (msg.header.type == MessageType::kStreamInfo && out.frames[msg.header.sender_id].empty())
      ++out.infos_before_frames[msg.header.sender_id];
    if (msg.header.type == MessageType::kMeshFrame) {
      out.receive_ns.push_back(NowNs());
      out.frames[msg.header.sender_id].push_back(std::move(**m));
    }
  }
  return out;
}

TEST(Relay, TwoPublishersEightViewersOverTcpAndWebSocket) {
  RelayConfig c = TestConfig();
  c.threads = 2;  // connections on both io threads: fan-out crosses threads
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  std::vector<std::unique_ptr<Client>> viewers;
  for (int i = 0; i < 8; ++i) {
    viewers.push_back(MustConnect(Url(i % 2 ? "ws" : "tcp", *relay),
                                  MakeHello(codec::Role::kViewer, "viewer" + std::to_string(i))));
    ASSERT_TRUE(viewers.back());
  }
  auto pub_tcp = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "rig-a"));
  auto pub_ws = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kPublisher, "rig-b"));
  ASSERT_TRUE(pub_tcp && pub_ws);
  EXPECT_NE(pub_tcp->client_id(), pub_ws->client_id());
  // Same host, same steady clock: the offset estimate is the true offset (0) within the round trip.
  EXPECT_LT(std::llabs(pub_tcp->clock_offset_ns()), 5'000'000);
  constexpr int kFrames = 20;
  const std::int64_t sent_from = NowNs();
  for (Client* p : {pub_tcp.get(), pub_ws.get()}) ASSERT_TRUE(p->Send(StreamInfoMsg(*p, 1)));
  for (int f = 0; f < kFrames; ++f) {
    for (Client* p : {pub_tcp.get(), pub_ws.get()})
      ASSERT_TRUE(p->Send(
          Frame(p->client_id(), 1, static_cast<std::uint64_t>(f), 3000 + 100 * f, f % 5 == 0)));
  }
  const std::vector<std::uint32_t> ids{pub_tcp->client_id(), pub_ws->client_id()};
  for (auto& v : viewers) {
    Collected got = Collect(*v, ids, kFrames, 10s);
    EXPECT_EQ(got.error, "");
    for (std::uint32_t id : ids) {
      ASSERT_EQ(got.frames[id].size(), static_cast<std::size_t>(kFrames)) << "sender " << id;
      EXPECT_EQ(got.infos_before_frames[id], 1);
      for (int f = 0; f < kFrames; ++f) {
        const Message& m = got.frames[id][static_cast<std::size_t>(f)];
        EXPECT_EQ(m.header.sequence, static_cast<std::uint64_t>(f));
        EXPECT_EQ(m.header.sender_id, id);
        EXPECT_EQ(m.payload().size(), static_cast<std::size_t>(3000 + 100 * f));
        EXPECT_TRUE(PayloadIsIntact(m));
        // On the relay clock (here the same as ours): between sending and receiving.
        EXPECT_GE(m.header.capture_time_ns, sent_from - 5'000'000);
        EXPECT_LE(m.header.capture_time_ns, NowNs());
      }
    }
  }
}

TEST(Relay, StatusListsRoomsSendersAndViewers) {
  auto relay = StartRelay(TestConfig());
  ASSERT_TRUE(relay);
  auto viewer = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "v1"));
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "rig"));
  ASSERT_TRUE(viewer && pub);
  ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 4)));
  ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 4, 0, 1000, true)));
  ASSERT_TRUE(ReceiveType(*viewer, MessageType::kMeshFrame, 5s));
  // The relay counts a message once its write completed, which may be just after it arrived.
  nlohmann::json doc;
  for (int i = 0; i < 100; ++i) {
    doc = nlohmann::json::parse(relay->Status());
    if (doc["rooms"][0]["viewers"][0]["sent_messages"].get<int>() >= 3) break;
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_EQ(doc["rooms"].size(), 1u);
  const auto& room = doc["rooms"][0];
  EXPECT_EQ(room["name"], "studio");
  ASSERT_EQ(room["senders"].size(), 1u);
  EXPECT_EQ(room["senders"][0]["name"], "rig");
  EXPECT_EQ(room["senders"][0]["id"], pub->client_id());
  ASSERT_EQ(room["senders"][0]["streams"].size(), 1u);
  EXPECT_EQ(room["senders"][0]["streams"][0]["stream_id"], 4);
  EXPECT_EQ(room["senders"][0]["streams"][0]["messages"], 2);
  ASSERT_EQ(room["viewers"].size(), 1u);
  EXPECT_EQ(room["viewers"][0]["name"], "v1");
  EXPECT_GE(room["viewers"][0]["sent_messages"].get<int>(), 3);  // welcome, info, frame
  EXPECT_EQ(room["viewers"][0]["dropped_frames"], 0);
  EXPECT_EQ(doc["connections"], 2);
  // The same document over HTTP.
  const std::string http = HttpGet(relay->port(), "/status");
  EXPECT_EQ(HttpStatus(http), 200);
  EXPECT_NE(http.find("\"name\":\"studio\""), std::string::npos);
}

TEST(Relay, WrongTokensAreRefusedWithAuth) {
  RelayConfig c = TestConfig();
  c.default_tokens = {"open-pub", ""};
  c.room_tokens["studio"] = {"pub-secret", "sub-secret"};
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  auto bad_pub =
      Client::Connect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p", "nope"), 5s);
  ASSERT_FALSE(bad_pub);
  EXPECT_EQ(bad_pub.error().message.rfind("auth: ", 0), 0u) << bad_pub.error().message;
  auto bad_sub = Client::Connect(Url("ws", *relay) + "?token=pub-secret",
                                 MakeHello(codec::Role::kViewer, "v"), 5s);
  ASSERT_FALSE(bad_sub);
  EXPECT_EQ(bad_sub.error().message.rfind("auth: ", 0), 0u) << bad_sub.error().message;
  // A publish token of one length against another: still refused (constant-time compare).
  auto short_pub =
      Client::Connect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p", "pub"), 5s);
  ASSERT_FALSE(short_pub);
  EXPECT_TRUE(MustConnect(Url("tcp", *relay) + "?token=pub-secret",
                          MakeHello(codec::Role::kPublisher, "p")));
  EXPECT_TRUE(MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "v", "sub-secret")));
  // Other rooms take the default tokens: open to viewers, publishers need "open-pub".
  EXPECT_TRUE(MustConnect(Url("tcp", *relay, "lobby"), MakeHello(codec::Role::kViewer, "v")));
  EXPECT_FALSE(
      Client::Connect(Url("tcp", *relay, "lobby"), MakeHello(codec::Role::kPublisher, "p"), 5s));
  // The error text never repeats a token.
  EXPECT_EQ(bad_pub.error().message.find("pub-secret"), std::string::npos);
  EXPECT_EQ(relay->Status().find("secret"), std::string::npos);
}

TEST(Relay, ForgedSenderIdIsRefused) {
  auto relay = StartRelay(TestConfig());
  ASSERT_TRUE(relay);
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  ASSERT_TRUE(pub);
  ASSERT_TRUE(pub->Send(Frame(pub->client_id() + 7, 1, 0, 100, true)));
  const std::string error = ReceiveError(*pub, 5s);
  EXPECT_EQ(error.rfind("auth: sender_id", 0), 0u) << error;
}

TEST(Relay, OversizedMessageClosesTheConnection) {
  RelayConfig c = TestConfig();
  c.limits.max_payload = 64 << 10;
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  auto pub = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kPublisher, "p"));
  ASSERT_TRUE(pub);
  ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 1, 0, 100 << 10, true)));
  const std::string error = ReceiveError(*pub, 5s);
  EXPECT_FALSE(error.empty());
  auto tcp = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  ASSERT_TRUE(tcp);
  ASSERT_TRUE(tcp->Send(Frame(tcp->client_id(), 1, 0, 100 << 10, true)));
  const std::string tcp_error = ReceiveError(*tcp, 5s);
  EXPECT_EQ(tcp_error.rfind("protocol: ", 0), 0u) << tcp_error;
  EXPECT_NE(tcp_error.find("payload"), std::string::npos) << tcp_error;
}

TEST(Relay, ConnectionRoomAndViewerLimits) {
  RelayConfig c = TestConfig();
  c.max_connections_per_address = 3;
  c.max_rooms = 1;
  c.max_viewers_per_room = 1;
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  auto first = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "a"));
  ASSERT_TRUE(first);
  auto second_viewer = Client::Connect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "b"), 5s);
  ASSERT_FALSE(second_viewer);
  EXPECT_EQ(second_viewer.error().message, "limit: too many viewers in this room");
  auto other_room =
      Client::Connect(Url("tcp", *relay, "other"), MakeHello(codec::Role::kPublisher, "p"), 5s);
  ASSERT_FALSE(other_room);
  EXPECT_EQ(other_room.error().message, "limit: too many rooms");
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  auto pub2 = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p2"));
  ASSERT_TRUE(pub && pub2);
  auto fourth = Client::Connect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p3"), 5s);
  ASSERT_FALSE(fourth);
  EXPECT_EQ(fourth.error().message, "limit: too many connections from this address");
}

TEST(Client, ConnectGivesUpAtItsTimeoutWhenTheServerSaysNothing) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  ASSERT_EQ(::listen(fd, 4), 0);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const std::string port = std::to_string(ntohs(a.sin_port));
  for (const char* scheme : {"tcp", "ws"}) {
    const auto t0 = Clock::now();
    auto c = Client::Connect(std::string(scheme) + "://127.0.0.1:" + port + "/room/x",
                             MakeHello(codec::Role::kViewer, "v"), 300ms);
    EXPECT_FALSE(c) << scheme;
    EXPECT_LT(Clock::now() - t0, 2s) << scheme;
  }
  ::close(fd);
}

TEST(Relay, SilentConnectionIsClosedAfterTheHelloTimeout) {
  RelayConfig c = TestConfig();
  c.hello_timeout = 300ms;
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  const int fd = RawConnect(relay->port());
  ASSERT_GE(fd, 0);
  const auto t0 = Clock::now();
  char b;
  EXPECT_EQ(::recv(fd, &b, 1, 0), 0);  // closed by the relay, not by our 3 s receive timeout
  EXPECT_LT(Clock::now() - t0, 2s);
  ::close(fd);
}

TEST(Relay, ViewerKilledMidFrameReconnectsAndPublisherCutOffMidFrame) {
  auto relay = StartRelay(TestConfig());
  ASSERT_TRUE(relay);
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  auto steady = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "steady"));
  ASSERT_TRUE(pub && steady);
  ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 1)));
  // A raw viewer that reads half a frame and vanishes.
  const int fd = RawConnect(relay->port());
  ASSERT_GE(fd, 0);
  codec::Hello hello = MakeHello(codec::Role::kViewer, "flaky");
  hello.room = "studio";
  RawSend(fd, codec::MakeJsonMessage(MessageType::kHello, hello));
  ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 1, 0, 200'000, true)));
  std::vector<char> buf(100'000);
  std::size_t got = 0;
  while (got < buf.size()) {
    const ssize_t n = ::recv(fd, buf.data() + got, buf.size() - got, 0);
    ASSERT_GT(n, 0);
    got += static_cast<std::size_t>(n);
  }
  ::close(fd);
  // A second raw publisher sends half a frame and vanishes: nothing of it reaches the viewers.
  const int pfd = RawConnect(relay->port());
  ASSERT_GE(pfd, 0);
  RawSend(pfd,
          codec::MakeJsonMessage(MessageType::kHello, MakeHello(codec::Role::kPublisher, "cut")));
  ::shutdown(pfd, SHUT_RD);
  ::close(pfd);
  for (int f = 1; f < 10; ++f)
    ASSERT_TRUE(
        pub->Send(Frame(pub->client_id(), 1, static_cast<std::uint64_t>(f), 50'000, f == 5)));
  auto again = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "flaky"));
  ASSERT_TRUE(again);
  for (int f = 10; f < 20; ++f)
    ASSERT_TRUE(
        pub->Send(Frame(pub->client_id(), 1, static_cast<std::uint64_t>(f), 50'000, f == 10)));
  // The reconnected viewer starts at a keyframe (5 or 10, depending on when the relay saw it
  // join) and then gets every frame.
  Collected late = Collect(*again, {pub->client_id()}, 15, 3s);
  const auto& frames = late.frames[pub->client_id()];
  ASSERT_GE(frames.size(), 10u);
  EXPECT_TRUE(frames[0].header.flags & codec::kFlagKeyframe);
  EXPECT_TRUE(frames[0].header.sequence == 5 || frames[0].header.sequence == 10);
  EXPECT_EQ(frames.back().header.sequence, 19u);
  EXPECT_EQ(frames.size(), 20 - frames[0].header.sequence);
  EXPECT_TRUE(PayloadIsIntact(frames.back()));
  Collected all = Collect(*steady, {pub->client_id()}, 20, 10s);
  EXPECT_EQ(all.frames[pub->client_id()].size(), 20u);
  const auto doc = nlohmann::json::parse(relay->Status());
  EXPECT_EQ(doc["rooms"][0]["viewers"].size(), 2u);  // the killed one is gone
  EXPECT_EQ(doc["rooms"][0]["senders"].size(), 1u);
}

TEST(Relay, ThrottledViewerLosesFramesOthersKeepTheirPace) {
  RelayConfig c = TestConfig();
  c.viewer_queue_bytes = 256 << 10;
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  ClientOptions slow;
  slow.receive_buffer_bytes = 4096;
  slow.receive_queue_messages = 2;
  auto stuck = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "stuck"), slow);
  auto fine = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "fine"));
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  ASSERT_TRUE(stuck && fine && pub);
  ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 1)));
  constexpr int kFrames = 120;
  std::thread reader([&] {
    Collected got = Collect(*fine, {pub->client_id()}, kFrames, 15s);
    ASSERT_EQ(got.frames[pub->client_id()].size(), static_cast<std::size_t>(kFrames));
    std::vector<double> late_ms;
    for (std::size_t i = 0; i < got.receive_ns.size(); ++i)
      late_ms.push_back(
          static_cast<double>(got.receive_ns[i] -
                              got.frames[pub->client_id()][i].header.capture_time_ns) *
          1e-6);
    std::sort(late_ms.begin(), late_ms.end());
    EXPECT_LT(late_ms[late_ms.size() / 2], 100.0) << "median latency of the fast viewer, ms";
  });
  double worst_send_ms = 0;
  for (int f = 0; f < kFrames; ++f) {
    auto frame = Frame(pub->client_id(), 1, static_cast<std::uint64_t>(f), 32 << 10, f % 10 == 0);
    const auto t0 = Clock::now();
    EXPECT_TRUE(pub->Send(frame));
    worst_send_ms = std::max(worst_send_ms,
                             std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    std::this_thread::sleep_for(5ms);
  }
  reader.join();
  EXPECT_LT(worst_send_ms, 20.0);
  const auto doc = nlohmann::json::parse(relay->Status());
  int stuck_drops = -1, fine_drops = -1;
  for (const auto& v : doc["rooms"][0]["viewers"]) {
    (v["name"] == "stuck" ? stuck_drops : fine_drops) = v["dropped_frames"].get<int>();
  }
  EXPECT_GT(stuck_drops, 0);
  EXPECT_EQ(fine_drops, 0);
}

TEST(Relay, ViewerBehindOnMapUpdatesIsDisconnected) {
  RelayConfig c = TestConfig();
  c.viewer_queue_bytes = 64 << 10;
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  ClientOptions slow;
  slow.receive_buffer_bytes = 4096;
  slow.receive_queue_messages = 2;
  auto viewer = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "slow"), slow);
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  ASSERT_TRUE(viewer && pub);
  for (std::uint64_t i = 0; i < 200; ++i) {
    codec::MessageHeader h;
    h.type = MessageType::kMapUpdate;
    h.sender_id = pub->client_id();
    h.stream_id = 9;
    h.sequence = i;
    std::vector<std::uint8_t> out;
    codec::AppendMessage(h, std::vector<std::uint8_t>(16 << 10, 7), out);
    ASSERT_TRUE(pub->Send(std::make_shared<const std::vector<std::uint8_t>>(std::move(out))));
  }
  // What was written before the overflow arrives in order (perhaps nothing), then the error.
  std::uint64_t next = 0;
  std::string error;
  const auto end = Clock::now() + 10s;
  while (error.empty() && Clock::now() < end) {
    auto m = viewer->Receive(50ms);
    if (!m) {
      error = m.error().message;
    } else if (*m && (*m)->header.type == MessageType::kMapUpdate) {
      EXPECT_EQ((*m)->header.sequence, next++);
    }
  }
  EXPECT_EQ(error.rfind("behind: ", 0), 0u) << error;
  EXPECT_LT(next, 200u);  // some were never sent: the viewer reconnects for a fresh snapshot
}

TEST(Relay, ServesStaticFilesAndRefusesTraversal) {
  testing::ScratchDir dir;
  const auto web = dir.path() / "web";
  std::filesystem::create_directories(web / "js");
  std::ofstream(web / "index.html") << "<h1>viewer</h1>";
  std::ofstream(web / "js" / "app.js") << "let x = 1;";
  std::ofstream(dir.path() / "secret.txt") << "do not serve";
  std::filesystem::create_directory_symlink(dir.path(), web / "out");
  RelayConfig c = TestConfig();
  c.web_root = web.string();
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  const std::uint16_t port = relay->port();
  const std::string index = HttpGet(port, "/");
  EXPECT_EQ(HttpStatus(index), 200);
  EXPECT_NE(index.find("<h1>viewer</h1>"), std::string::npos);
  EXPECT_NE(index.find("text/html"), std::string::npos);
  EXPECT_EQ(HttpStatus(HttpGet(port, "/js/app.js")), 200);
  EXPECT_EQ(HttpStatus(HttpGet(port, "/missing.html")), 404);
  for (const char* bad :
       {"/../secret.txt", "/js/../../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E%2Fsecret.txt",
        "/out/secret.txt", "//etc/passwd", "/..%5csecret.txt", "/%00"}) {
    const std::string res = HttpGet(port, bad);
    EXPECT_EQ(HttpStatus(res), 403) << bad;
    EXPECT_EQ(res.find("do not serve"), std::string::npos) << bad;
  }
}

TEST(Relay, TlsAndWssWithASelfSignedCertificate) {
  testing::ScratchDir dir;
  const std::string cert = (dir.path() / "cert.pem").string();
  const std::string key = (dir.path() / "key.pem").string();
  const std::string cmd =
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
      "-addext subjectAltName=IP:127.0.0.1,DNS:localhost -keyout " +
      key + " -out " + cert + " >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "openssl could not make a certificate";
  RelayConfig c = TestConfig();
  c.tls_cert = cert;
  c.tls_key = key;
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  EXPECT_TRUE(relay->tls());
  ClientOptions trust;
  trust.ca_file = cert;
  auto viewer = MustConnect(Url("wss", *relay), MakeHello(codec::Role::kViewer, "v"), trust);
  auto pub = MustConnect(Url("tls", *relay), MakeHello(codec::Role::kPublisher, "p"), trust);
  ASSERT_TRUE(viewer && pub);
  ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 1)));
  ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 1, 0, 40'000, true)));
  auto frame = ReceiveType(*viewer, MessageType::kMeshFrame, 5s);
  ASSERT_TRUE(frame);
  EXPECT_TRUE(PayloadIsIntact(*frame));
  // The same port still speaks plain TCP; a client that does not trust the certificate fails.
  EXPECT_TRUE(MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "plain")));
  auto untrusted = Client::Connect(Url("tls", *relay), MakeHello(codec::Role::kViewer, "v"), 5s);
  ASSERT_FALSE(untrusted);
  EXPECT_NE(untrusted.error().message.find("TLS"), std::string::npos) << untrusted.error().message;
}

TEST(Relay, RecordsAndReplays) {
  testing::ScratchDir dir;
  RelayConfig c = TestConfig();
  c.record_dir = (dir.path() / "rec").string();
  std::vector<std::uint64_t> sequences;
  {
    auto relay = StartRelay(c);
    ASSERT_TRUE(relay);
    ClientOptions no_stats;
    no_stats.stats_interval = 0ms;
    auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"), no_stats);
    ASSERT_TRUE(pub);
    ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 2)));
    const std::int64_t t0 = NowNs();
    for (int f = 0; f < 8; ++f)
      ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 2, static_cast<std::uint64_t>(f), 5000, f == 0,
                                  t0 + f * 10'000'000)));
    pub->Close();
  }
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir.path() / "rec" / "studio"))
    files.push_back(e.path());
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files[0].extension(), ".tmrec");
  EXPECT_EQ(files[0].filename().string().size(), std::string("20260101-120000-1.tmrec").size());

  c.record_dir.clear();
  auto relay = StartRelay(c);
  ASSERT_TRUE(relay);
  auto viewer = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "v"));
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "replay"));
  ASSERT_TRUE(viewer && pub);
  const auto t0 = Clock::now();
  auto replayed = ReplayRecording(files[0].string(), *pub, /*realtime=*/true);
  ASSERT_TRUE(replayed) << replayed.error().message;
  EXPECT_EQ(replayed->messages, 9u);   // stream info and 8 frames; the bye is not re-sent
  EXPECT_GE(Clock::now() - t0, 60ms);  // real time: 70 ms between the first and last frame
  Collected got = Collect(*viewer, {pub->client_id()}, 8, 5s);
  ASSERT_EQ(got.frames[pub->client_id()].size(), 8u);
  EXPECT_EQ(got.infos_before_frames[pub->client_id()], 1);
  for (std::size_t f = 0; f < 8; ++f) {
    const Message& m = got.frames[pub->client_id()][f];
    EXPECT_EQ(m.header.sequence, f);
    EXPECT_EQ(m.payload().size(), 5000u);
    if (f > 0) {
      const std::int64_t gap =
          m.header.capture_time_ns - got.frames[pub->client_id()][f - 1].header.capture_time_ns;
      EXPECT_NEAR(static_cast<double>(gap), 10e6, 1e5);  // the recorded spacing survives
    }
  }
  auto missing = ReplayRecording((dir.path() / "none.tmrec").string(), *pub, false);
  EXPECT_FALSE(missing);
}

TEST(Relay, LateViewerGetsStreamInfoAndStartsAtAKeyframe) {
  auto relay = StartRelay(TestConfig());
  ASSERT_TRUE(relay);
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  ASSERT_TRUE(pub);
  ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 3)));
  ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 3, 0, 100, true)));
  // Make sure the relay has the stream info before the viewer joins.
  for (int i = 0; i < 100 && relay->Status().find("\"stream_id\":3") == std::string::npos; ++i)
    std::this_thread::sleep_for(10ms);
  auto viewer = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "late"));
  ASSERT_TRUE(viewer);
  ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 3, 1, 100, false)));
  ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 3, 2, 100, true)));
  auto info = ReceiveType(*viewer, MessageType::kStreamInfo, 5s);
  ASSERT_TRUE(info);
  auto parsed = codec::ParseStreamInfo(info->payload());
  ASSERT_TRUE(parsed);
  EXPECT_EQ(parsed->stream_id, 3u);
  auto frame = ReceiveType(*viewer, MessageType::kMeshFrame, 5s);
  ASSERT_TRUE(frame);
  EXPECT_EQ(frame->header.sequence, 2u);  // the delta before it is useless to this viewer
}

TEST(Relay, PublisherGetsStatsWithViewersAndClockSamples) {
  auto relay = StartRelay(TestConfig());
  ASSERT_TRUE(relay);
  ClientOptions fast;
  fast.stats_interval = 100ms;
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"), fast);
  auto v1 = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "v1"));
  auto v2 = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "v2"));
  ASSERT_TRUE(pub && v1 && v2);
  std::optional<codec::Stats> last;
  const auto end = Clock::now() + 5s;
  while (Clock::now() < end && (!last || last->viewers != 2 || last->echo_client_time_ns == 0)) {
    auto m = ReceiveType(*pub, MessageType::kStats, 1s);
    if (m) last = *codec::ParseStats(m->payload());
  }
  ASSERT_TRUE(last);
  EXPECT_EQ(last->viewers, 2u);
  EXPECT_EQ(last->wanted_tier, 0u);
  EXPECT_GT(last->echo_client_time_ns, 0);
  // Refined by round trips on loopback: well under a millisecond.
  EXPECT_LT(pub->round_trip_ns(), 50'000'000);
  EXPECT_LT(std::llabs(pub->clock_offset_ns()), 5'000'000);
  // The relay's own estimate of the publisher's clock, from the publisher's stats (a full sample
  // needs one stats message each way).
  std::int64_t relay_rtt = -1, relay_offset = 0;
  for (int i = 0; i < 100 && relay_rtt < 0; ++i) {
    const auto doc = nlohmann::json::parse(relay->Status());
    relay_rtt = doc["rooms"][0]["senders"][0]["clock_rtt_ns"].get<std::int64_t>();
    relay_offset = doc["rooms"][0]["senders"][0]["clock_offset_ns"].get<std::int64_t>();
    std::this_thread::sleep_for(30ms);
  }
  EXPECT_GE(relay_rtt, 0);
  EXPECT_LT(relay_rtt, 50'000'000);
  EXPECT_LT(std::llabs(relay_offset), 5'000'000);
}

TEST(Relay, ViewersGetTheTierTheyAskForAndPublishersHearTheWantedTier) {
  auto relay = StartRelay(TestConfig());
  ASSERT_TRUE(relay);
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  auto best = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kViewer, "best"));
  auto small = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "small"));
  ASSERT_TRUE(pub && best && small);
  codec::MessageHeader h;
  h.sender_id = small->client_id();
  ASSERT_TRUE(small->Send(std::make_shared<const std::vector<std::uint8_t>>(
      codec::MakeJsonMessage(MessageType::kControl, codec::Control{"tier", 1, 0}, h))));
  ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 10, 0)));
  ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 11, 1)));
  // The request takes effect at the relay's next decision (every stats interval).
  auto small_tier = [&] {
    const auto doc = nlohmann::json::parse(relay->Status());
    for (const auto& v : doc["rooms"][0]["viewers"])
      if (v["name"] == "small") return v["tier"].get<int>();
    return -1;
  };
  for (int i = 0; i < 200 && small_tier() != 1; ++i) std::this_thread::sleep_for(10ms);
  ASSERT_EQ(small_tier(), 1);
  for (int f = 0; f < 6; ++f) {
    ASSERT_TRUE(
        pub->Send(Frame(pub->client_id(), 10, static_cast<std::uint64_t>(f), 2000, f % 3 == 0)));
    ASSERT_TRUE(
        pub->Send(Frame(pub->client_id(), 11, static_cast<std::uint64_t>(f), 500, f % 3 == 0)));
  }
  Collected b = Collect(*best, {pub->client_id()}, 6, 5s);
  Collected s = Collect(*small, {pub->client_id()}, 6, 5s);
  ASSERT_EQ(b.frames[pub->client_id()].size(), 6u);
  ASSERT_EQ(s.frames[pub->client_id()].size(), 6u);
  for (const Message& m : b.frames[pub->client_id()]) EXPECT_EQ(m.header.stream_id, 10u);
  for (const Message& m : s.frames[pub->client_id()]) EXPECT_EQ(m.header.stream_id, 11u);
  // Both tiers are watched: the publisher must keep tier 0; with the best viewer gone, tier 1.
  auto wanted = [&](std::uint32_t tier) {
    const auto end = Clock::now() + 5s;
    while (Clock::now() < end) {
      auto m = ReceiveType(*pub, MessageType::kStats, 1s);
      if (!m) continue;
      auto st = codec::ParseStats(m->payload());
      if (st && st->wanted_tier == tier) return st->viewers;
    }
    return 0u;
  };
  EXPECT_EQ(wanted(0), 2u);
  best->Close();
  EXPECT_EQ(wanted(1), 1u);
  // "auto" hands the choice back to the relay: a link without drops gets the best tier again.
  ASSERT_TRUE(small->Send(std::make_shared<const std::vector<std::uint8_t>>(
      codec::MakeJsonMessage(MessageType::kControl, codec::Control{"auto", 0, 0}, h))));
  for (int i = 0; i < 300 && small_tier() != 0; ++i) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(small_tier(), 0);
}

TEST(Relay, ViewersGetTheTiersBeingSentNotJustAdvertised) {
  // The sender advertises four tiers and, after its first frames, sends only tiers 2 and 3: a
  // viewer taking tier 0 gets the best tier that is being sent.
  auto relay = StartRelay(TestConfig());
  ASSERT_TRUE(relay);
  auto pub = MustConnect(Url("tcp", *relay), MakeHello(codec::Role::kPublisher, "p"));
  auto viewer = MustConnect(Url("ws", *relay), MakeHello(codec::Role::kViewer, "v"));
  ASSERT_TRUE(pub && viewer);
  for (std::uint32_t t = 0; t < 4; ++t) ASSERT_TRUE(pub->Send(StreamInfoMsg(*pub, 20 + t, t)));
  // Past the first eight mesh frames, tiers 0 and 1 (never sent) no longer count.
  for (int f = 0; f < 20; ++f) {
    ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 22, static_cast<std::uint64_t>(f), 300, true)));
    ASSERT_TRUE(pub->Send(Frame(pub->client_id(), 23, static_cast<std::uint64_t>(f), 100, true)));
  }
  Collected got = Collect(*viewer, {pub->client_id()}, 6, 5s);
  ASSERT_GE(got.frames[pub->client_id()].size(), 6u);
  for (const Message& m : got.frames[pub->client_id()]) EXPECT_EQ(m.header.stream_id, 22u);
}

TEST(RelayUrl, ParsesSchemesPortsRoomsAndTokens) {
  auto u = ParseRelayUrl("wss://relay.example:8443/room/stage-1?token=abc&x=1");
  ASSERT_TRUE(u);
  EXPECT_EQ(u->scheme, "wss");
  EXPECT_EQ(u->host, "relay.example");
  EXPECT_EQ(u->port, 8443);
  EXPECT_EQ(u->room, "stage-1");
  EXPECT_EQ(u->token, "abc");
  auto v6 = ParseRelayUrl("tcp://[::1]:7000/room/a");
  ASSERT_TRUE(v6);
  EXPECT_EQ(v6->host, "::1");
  EXPECT_EQ(v6->port, 7000);
  EXPECT_FALSE(ParseRelayUrl("http://x:1/room/a"));
  EXPECT_FALSE(ParseRelayUrl("tcp://x:99999/room/a"));
  auto bad_room = ParseRelayUrl("tcp://x:1/room/a b?token=s3cret");
  ASSERT_FALSE(bad_room);
  EXPECT_EQ(bad_room.error().message.find("s3cret"), std::string::npos);
}

}  // namespace
}  // namespace telemesh::transport
