// The relay's UDP path (docs/relay.md, "UDP") over loopback: a viewer on UDP gets a publisher's
// frames (up to 300 KB) whole and in order, a lost datagram loses only its frame, and a forged
// subscription (wrong key) gets nothing. Every wait has a deadline.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "telemesh/codec/messages.hpp"
#include "telemesh/transport/client.hpp"
#include "telemesh/transport/clock.hpp"
#include "telemesh/transport/relay.hpp"
#include "telemesh/transport/udp.hpp"

namespace telemesh::transport {
namespace {

using namespace std::chrono_literals;
using codec::MessageType;
using Clock = std::chrono::steady_clock;

sockaddr_in Loopback(std::uint16_t port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  return a;
}

// A UDP port that was free a moment ago (the relay's udp_port has no "ephemeral" value).
std::uint16_t FreeUdpPort() {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a = Loopback(0);
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

struct Fixture {
  std::unique_ptr<Relay> relay;
  std::unique_ptr<Client> pub;
  std::string url;
};

Fixture Start() {
  RelayConfig c;
  c.duration = 20s;
  c.udp_port = FreeUdpPort();
  Fixture f;
  auto relay = Relay::Start(c);
  EXPECT_TRUE(relay) << (relay ? "" : relay.error().message);
  if (!relay) return f;
  f.relay = std::move(*relay);
  f.url = "tcp://127.0.0.1:" + std::to_string(f.relay->port()) + "/room/studio";
  codec::Hello hello;
  hello.role = codec::Role::kPublisher;
  auto pub = Client::Connect(f.url, hello, 5s);
  EXPECT_TRUE(pub);
  if (pub) f.pub = std::move(*pub);
  return f;
}

std::unique_ptr<Client> Viewer(const std::string& url, const ClientOptions& options) {
  codec::Hello hello;
  hello.role = codec::Role::kViewer;
  auto c = Client::Connect(url, hello, 5s, options);
  EXPECT_TRUE(c) << (c ? "" : c.error().message);
  return c ? std::move(*c) : nullptr;
}

bool WaitUdp(const Client& c) {
  const auto end = Clock::now() + 2s;
  while (!c.udp_active() && Clock::now() < end) std::this_thread::sleep_for(5ms);
  return c.udp_active();
}

std::shared_ptr<const std::vector<std::uint8_t>> Info(const Client& pub) {
  codec::StreamInfo info;
  info.stream_id = 1;
  info.geometry = "test";
  info.appearance = "none";
  codec::MessageHeader h;
  h.stream_id = 1;
  h.sender_id = pub.client_id();
  return std::make_shared<const std::vector<std::uint8_t>>(
      codec::MakeJsonMessage(MessageType::kStreamInfo, info, h));
}

// A keyframe whose payload repeats its sequence, so the viewer can check it arrived whole.
std::shared_ptr<const std::vector<std::uint8_t>> Frame(const Client& pub, std::uint64_t seq,
                                                       std::size_t size) {
  codec::MessageHeader h;
  h.type = MessageType::kMeshFrame;
  h.flags = codec::kFlagKeyframe;
  h.stream_id = 1;
  h.sender_id = pub.client_id();
  h.sequence = seq;
  h.capture_time_ns = NowNs();
  std::vector<std::uint8_t> payload(size);
  for (std::size_t i = 0; i < size; ++i) payload[i] = static_cast<std::uint8_t>(seq * 7 + i);
  std::vector<std::uint8_t> out;
  codec::AppendMessage(h, payload, out);
  return std::make_shared<const std::vector<std::uint8_t>>(std::move(out));
}

bool Intact(const Message& m) {
  const auto p = m.payload();
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p[i] != static_cast<std::uint8_t>(m.header.sequence * 7 + i)) return false;
  return true;
}

// Mesh frames received until `last` arrives or the deadline passes.
std::vector<Message> Frames(Client& c, std::uint64_t last, std::chrono::milliseconds within) {
  std::vector<Message> out;
  const auto end = Clock::now() + within;
  while (Clock::now() < end) {
    auto m = c.Receive(20ms);
    if (!m) break;
    if (!*m || (*m)->header.type != MessageType::kMeshFrame) continue;
    out.push_back(std::move(**m));
    if (out.back().header.sequence == last) break;
  }
  return out;
}

TEST(RelayUdp, ViewerGetsFramesUpTo300KbInOrder) {
  Fixture f = Start();
  ASSERT_TRUE(f.pub);
  ClientOptions options;
  options.udp = true;
  auto viewer = Viewer(f.url, options);
  auto tcp_viewer = Viewer(f.url, {});  // the same frames over TCP, for comparison
  ASSERT_TRUE(viewer && tcp_viewer);
  ASSERT_TRUE(WaitUdp(*viewer));
  EXPECT_FALSE(tcp_viewer->udp_active());
  ASSERT_TRUE(f.pub->Send(Info(*f.pub)));
  constexpr int kFrames = 16;
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_TRUE(f.pub->Send(Frame(*f.pub, static_cast<std::uint64_t>(i), 20'000u * (i + 1))));
    std::this_thread::sleep_for(10ms);  // a camera's pace, not a burst
  }
  const auto got = Frames(*viewer, kFrames - 1, 5s);
  ASSERT_GE(got.size(), kFrames * 3u / 4) << "most frames arrive on loopback";
  for (std::size_t i = 0; i < got.size(); ++i) {
    if (i > 0) {
      EXPECT_GT(got[i].header.sequence, got[i - 1].header.sequence) << "in order";
    }
    EXPECT_EQ(got[i].payload().size(), 20'000u * (got[i].header.sequence + 1));
    EXPECT_TRUE(Intact(got[i]));
  }
  EXPECT_EQ(got.back().header.sequence, kFrames - 1u);  // the 300 KB frame
  EXPECT_EQ(Frames(*tcp_viewer, kFrames - 1, 5s).size(), static_cast<std::size_t>(kFrames));
}

TEST(RelayUdp, ALostDatagramLosesOnlyItsFrame) {
  Fixture f = Start();
  ASSERT_TRUE(f.pub);
  ClientOptions options;
  options.udp = true;
  // Frames of 5000 bytes are 5 fragments: datagram 17 is the third of frame 3.
  options.udp_drop_datagram = 17;
  auto viewer = Viewer(f.url, options);
  ASSERT_TRUE(viewer);
  ASSERT_TRUE(WaitUdp(*viewer));
  ASSERT_TRUE(f.pub->Send(Info(*f.pub)));
  constexpr int kFrames = 10;
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_TRUE(f.pub->Send(Frame(*f.pub, static_cast<std::uint64_t>(i), 4960)));
    std::this_thread::sleep_for(5ms);
  }
  std::vector<std::uint64_t> seqs;
  for (const Message& m : Frames(*viewer, kFrames - 1, 5s)) {
    EXPECT_TRUE(Intact(m));
    seqs.push_back(m.header.sequence);
  }
  EXPECT_EQ(seqs, (std::vector<std::uint64_t>{0, 1, 2, 4, 5, 6, 7, 8, 9}));
}

TEST(RelayUdp, WrongKeyGetsNothing) {
  Fixture f = Start();
  ASSERT_TRUE(f.pub);
  ClientOptions options;
  options.udp = true;
  auto viewer = Viewer(f.url, options);
  ASSERT_TRUE(viewer);
  ASSERT_TRUE(WaitUdp(*viewer));
  // Someone who knows the viewer's id but not its key.
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in any = Loopback(0);
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&any), sizeof any), 0);
  // The offer's port is what the relay was configured with: read it back from a plain viewer.
  auto plain = Viewer(f.url, {});
  ASSERT_TRUE(plain);
  std::optional<UdpOffer> offer;
  for (auto end = Clock::now() + 2s; !offer && Clock::now() < end;) {
    auto m = plain->Receive(20ms);
    ASSERT_TRUE(m);
    if (*m && (*m)->header.type == MessageType::kStats)
      if (auto s = codec::ParseStats((*m)->payload())) offer = AsUdpOffer(*s);
  }
  ASSERT_TRUE(offer) << "every viewer is offered UDP";
  for (std::uint32_t key : {0u, 1u, 0xFFFFFFFFu}) {
    const auto forged = WriteUdpSubscription({viewer->client_id(), key});
    const sockaddr_in to = Loopback(offer->port);
    sendto(fd, forged.data(), forged.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }
  std::this_thread::sleep_for(20ms);
  ASSERT_TRUE(f.pub->Send(Info(*f.pub)));
  for (int i = 0; i < 5; ++i)
    ASSERT_TRUE(f.pub->Send(Frame(*f.pub, static_cast<std::uint64_t>(i), 3000)));
  pollfd p{fd, POLLIN, 0};
  EXPECT_EQ(poll(&p, 1, 300), 0) << "no echo, no fragments for a wrong key";
  close(fd);
  EXPECT_EQ(Frames(*viewer, 4, 3s).size(), 5u) << "the real viewer keeps its frames";
}

}  // namespace
}  // namespace telemesh::transport

namespace telemesh::transport {
namespace {

TEST(RelayUdp, OfferAndSubscriptionRoundTrip) {
  // The offer survives the Stats JSON with a key of every magnitude.
  for (std::uint32_t key : {0u, 1u, 0x7FFFFFFFu, 0x80000000u, 0xFFFFFFFFu}) {
    auto parsed = codec::ParseStats(codec::ToPayload(MakeUdpOffer(key, 40001)));
    ASSERT_TRUE(parsed) << parsed.error().message;
    const auto offer = AsUdpOffer(*parsed);
    ASSERT_TRUE(offer);
    EXPECT_EQ(offer->key, key);
    EXPECT_EQ(offer->port, 40001);
  }
  codec::Stats ordinary;  // a stats reply: clock fields set
  ordinary.relay_send_ns = 5;
  ordinary.tier = 1;
  EXPECT_FALSE(AsUdpOffer(ordinary));
  EXPECT_FALSE(AsUdpOffer(MakeUdpOffer(7, 0)));  // no port
  const auto d = WriteUdpSubscription({0x01020304, 0xA0B0C0D0});
  const auto s = ParseUdpSubscription(d);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->client_id, 0x01020304u);
  EXPECT_EQ(s->key, 0xA0B0C0D0u);
  EXPECT_FALSE(ParseUdpSubscription(std::span(d).first(11)));
  auto bad = d;
  bad[0] = 'X';
  EXPECT_FALSE(ParseUdpSubscription(bad));
}

}  // namespace
}  // namespace telemesh::transport
