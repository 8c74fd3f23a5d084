// The wire format: round trips, the CRC32C check values, and refusals that name the field.
#include "telemesh/codec/wire.hpp"

#include <string>

#include <gtest/gtest.h>

namespace telemesh::codec {
namespace {

std::vector<std::uint8_t> Payload(std::string_view s) { return {s.begin(), s.end()}; }

MessageHeader Header(MessageType type) {
  MessageHeader h;
  h.type = type;
  h.flags = kFlagKeyframe;
  h.stream_id = 7;
  h.sender_id = 0x01020304;
  h.sequence = 0x1122334455667788ull;
  h.capture_time_ns = -123456789012345;
  return h;
}

TEST(Crc32c, MatchesTheStandardCheckValues) {
  // RFC 3720 B.4 and the usual "123456789" check value.
  const auto digits = Payload("123456789");
  EXPECT_EQ(Crc32c(digits), 0xE3069283u);
  const std::vector<std::uint8_t> zeros(32, 0), ones(32, 0xFF);
  EXPECT_EQ(Crc32c(zeros), 0x8A9136AAu);
  EXPECT_EQ(Crc32c(ones), 0x62A8AB43u);
  std::vector<std::uint8_t> ascending(32);
  for (int i = 0; i < 32; ++i)
    ascending[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(i);
  EXPECT_EQ(Crc32c(ascending), 0x46DD794Eu);
  // Chained calls equal one call, at every split (the 8-byte loop and the tail).
  for (std::size_t split = 0; split <= ascending.size(); ++split) {
    const std::span<const std::uint8_t> all(ascending);
    EXPECT_EQ(Crc32c(all.subspan(split), Crc32c(all.first(split))), 0x46DD794Eu) << split;
  }
}

TEST(Wire, RoundTripKeepsEveryField) {
  const auto payload = Payload("binary \x01\x02 payload");
  std::vector<std::uint8_t> bytes;
  AppendMessage(Header(MessageType::kMeshFrame), payload, bytes);
  ASSERT_EQ(bytes.size(), kHeaderSize + payload.size());
  auto m = ParseMessage(bytes, {});
  ASSERT_TRUE(m) << m.error().ToString();
  const MessageHeader want = Header(MessageType::kMeshFrame);
  EXPECT_EQ(m->header.type, want.type);
  EXPECT_EQ(m->header.flags, want.flags);
  EXPECT_EQ(m->header.stream_id, want.stream_id);
  EXPECT_EQ(m->header.sender_id, want.sender_id);
  EXPECT_EQ(m->header.sequence, want.sequence);
  EXPECT_EQ(m->header.capture_time_ns, want.capture_time_ns);
  EXPECT_EQ(m->header.payload_size, payload.size());
  EXPECT_EQ(std::vector<std::uint8_t>(m->payload.begin(), m->payload.end()), payload);
  // Little-endian layout as documented.
  EXPECT_EQ(bytes[0], 'T');
  EXPECT_EQ(bytes[3], 'H');
  EXPECT_EQ(bytes[12], 0x04);
  EXPECT_EQ(bytes[16], 0x88);
}

TEST(Wire, EveryFlippedBitIsCaught) {
  const auto payload = Payload("{\"reason\":\"done\"}");
  std::vector<std::uint8_t> bytes;
  AppendMessage(Header(MessageType::kBye), payload, bytes);
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    for (int b = 0; b < 8; ++b) {
      auto bad = bytes;
      bad[i] ^= static_cast<std::uint8_t>(1u << b);
      EXPECT_FALSE(ParseMessage(bad, {})) << "byte " << i << " bit " << b;
    }
  }
}

TEST(Wire, RefusalsNameTheField) {
  std::vector<std::uint8_t> good;
  AppendMessage(Header(MessageType::kAudio), Payload("abc"), good);
  auto expect_error = [](std::vector<std::uint8_t> bytes, const std::string& field, ErrorCode code,
                         const WireLimits& limits = {}) {
    auto m = ParseMessage(bytes, limits);
    ASSERT_FALSE(m) << field;
    EXPECT_NE(m.error().message.find(field), std::string::npos) << m.error().message;
    EXPECT_EQ(m.error().code, code) << m.error().message;
  };
  expect_error({good.begin(), good.begin() + 39}, "header: 39 bytes", ErrorCode::kCorrupt);
  auto v = good;
  v[0] = 'X';
  expect_error(v, "magic", ErrorCode::kCorrupt);
  v = good;
  v[4] = 2;
  expect_error(v, "version: 2", ErrorCode::kUnsupported);
  v = good;
  v[5] = 0;
  expect_error(v, "type: 0", ErrorCode::kCorrupt);
  v[5] = 11;
  expect_error(v, "type: 11", ErrorCode::kCorrupt);
  v = good;
  v[7] = 0x80;
  expect_error(v, "flags", ErrorCode::kCorrupt);
  v = good;
  v.push_back(0);
  expect_error(v, "payload_size: 3 but the message has 4", ErrorCode::kCorrupt);
  v = good;
  v.back() ^= 1;
  expect_error(v, "crc32c", ErrorCode::kCorrupt);
  // Oversized: refused from the header alone, before the payload arrives.
  WireLimits small;
  small.max_payload = 2;
  expect_error(good, "payload_size: 3 bytes exceeds the limit of 2", ErrorCode::kOutOfRange, small);
  auto h = ParseHeader(std::span(good).first(kHeaderSize), small);
  EXPECT_FALSE(h);
  // JSON messages have their own, smaller limit.
  std::vector<std::uint8_t> hello;
  AppendMessage(Header(MessageType::kHello), std::vector<std::uint8_t>(70 << 10, ' '), hello);
  expect_error(hello, "exceeds the limit of 65536 for a hello message", ErrorCode::kOutOfRange);
}

TEST(StreamParser, SplitsMessagesFedInAnyPieces) {
  std::vector<std::uint8_t> stream;
  for (int i = 0; i < 20; ++i) {
    MessageHeader h = Header(MessageType::kMeshFrame);
    h.sequence = static_cast<std::uint64_t>(i);
    AppendMessage(
        h,
        std::vector<std::uint8_t>(static_cast<std::size_t>(i * 37), static_cast<std::uint8_t>(i)),
        stream);
  }
  for (std::size_t piece : {1u, 7u, 40u, 333u, 100000u}) {
    StreamParser parser;
    std::uint64_t next = 0;
    for (std::size_t at = 0; at < stream.size(); at += piece) {
      parser.Feed(std::span(stream).subspan(at, std::min(piece, stream.size() - at)));
      for (;;) {
        auto r = parser.Next();
        ASSERT_TRUE(r) << r.error().ToString();
        if (!r->ready) break;
        EXPECT_EQ(r->message.header.sequence, next);
        EXPECT_EQ(r->message.payload.size(), next * 37);
        for (std::uint8_t b : r->message.payload) ASSERT_EQ(b, static_cast<std::uint8_t>(next));
        ++next;
      }
    }
    EXPECT_EQ(next, 20u) << "piece " << piece;
    EXPECT_EQ(parser.buffered(), 0u);
  }
}

TEST(StreamParser, RefusesAnOversizedMessageFromItsHeader) {
  WireLimits limits;
  limits.max_payload = 1000;
  StreamParser parser(limits);
  std::vector<std::uint8_t> big;
  AppendMessage(Header(MessageType::kMeshFrame), std::vector<std::uint8_t>(5000), big);
  parser.Feed(std::span(big).first(kHeaderSize));  // only the header has arrived
  auto r = parser.Next();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("payload_size: 5000"), std::string::npos);
}

}  // namespace
}  // namespace telemesh::codec
