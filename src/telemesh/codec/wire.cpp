#include "telemesh/codec/wire.hpp"

#include <array>
#include <cstring>

#include <fmt/format.h>

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

// Slicing-by-8 tables for the reflected Castagnoli polynomial 0x82F63B78.
struct Crc32cTables {
  std::array<std::array<std::uint32_t, 256>, 8> t{};
  constexpr Crc32cTables() {
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0x82F6'3B78u : c >> 1;
      t[0][i] = c;
    }
    for (std::size_t s = 1; s < 8; ++s) {
      for (std::uint32_t i = 0; i < 256; ++i)
        t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xFF];
    }
  }
};
constexpr Crc32cTables kCrc;

Error Bad(ErrorCode code, std::string message) {
  return Error{code, "wire message: " + std::move(message)};
}

}  // namespace

std::string_view MessageTypeName(MessageType type) {
  switch (type) {
    case MessageType::kHello:
      return "hello";
    case MessageType::kWelcome:
      return "welcome";
    case MessageType::kStreamInfo:
      return "stream info";
    case MessageType::kMeshFrame:
      return "mesh frame";
    case MessageType::kAudio:
      return "audio";
    case MessageType::kStats:
      return "stats";
    case MessageType::kControl:
      return "control";
    case MessageType::kMapUpdate:
      return "map update";
    case MessageType::kBye:
      return "bye";
    case MessageType::kError:
      return "error";
  }
  return "unknown";
}

bool IsJsonType(MessageType type) {
  switch (type) {
    case MessageType::kMeshFrame:
    case MessageType::kAudio:
    case MessageType::kMapUpdate:
      return false;
    default:
      return true;
  }
}

std::uint32_t Crc32c(std::span<const std::uint8_t> bytes, std::uint32_t crc) {
  std::uint32_t c = ~crc;
  const std::uint8_t* p = bytes.data();
  std::size_t n = bytes.size();
  const auto& t = kCrc.t;
  while (n >= 8) {
    const std::uint32_t lo = Load32(p) ^ c;
    const std::uint32_t hi = Load32(p + 4);
    c = t[7][lo & 0xFF] ^ t[6][(lo >> 8) & 0xFF] ^ t[5][(lo >> 16) & 0xFF] ^ t[4][lo >> 24] ^
        t[3][hi & 0xFF] ^ t[2][(hi >> 8) & 0xFF] ^ t[1][(hi >> 16) & 0xFF] ^ t[0][hi >> 24];
    p += 8;
    n -= 8;
  }
  while (n--) c = (c >> 8) ^ t[0][(c ^ *p++) & 0xFF];
  return ~c;
}

Expected<MessageHeader> ParseHeader(std::span<const std::uint8_t> bytes, const WireLimits& limits) {
  if (bytes.size() < kHeaderSize) {
    return Unexpected(Bad(ErrorCode::kCorrupt, fmt::format("header: {} bytes, a header has {}",
                                                           bytes.size(), kHeaderSize)));
  }
  const std::uint8_t* p = bytes.data();
  const std::uint32_t magic = Load32(p);
  if (magic != kWireMagic) {
    return Unexpected(Bad(ErrorCode::kCorrupt,
                          fmt::format("magic: {:#010x} is not {:#010x}", magic, kWireMagic)));
  }
  if (p[4] != kWireVersion) {
    return Unexpected(
        Bad(ErrorCode::kUnsupported,
            fmt::format("version: {} (this build reads version {})", p[4], kWireVersion)));
  }
  if (p[5] == 0 || p[5] > kMaxMessageType) {
    return Unexpected(
        Bad(ErrorCode::kCorrupt, fmt::format("type: {} is not a message type", p[5])));
  }
  MessageHeader h;
  h.type = static_cast<MessageType>(p[5]);
  h.flags = static_cast<std::uint16_t>(p[6] | p[7] << 8);
  if ((h.flags & ~kKnownFlags) != 0) {
    return Unexpected(
        Bad(ErrorCode::kCorrupt, fmt::format("flags: {:#06x} has unknown bits", h.flags)));
  }
  h.stream_id = Load32(p + 8);
  h.sender_id = Load32(p + 12);
  h.sequence = Load64(p + 16);
  h.capture_time_ns = static_cast<std::int64_t>(Load64(p + 24));
  h.payload_size = Load32(p + 32);
  h.crc32c = Load32(p + 36);
  const std::uint32_t limit = IsJsonType(h.type) ? limits.max_json_payload : limits.max_payload;
  if (h.payload_size > limit) {
    return Unexpected(
        Bad(ErrorCode::kOutOfRange,
            fmt::format("payload_size: {} bytes exceeds the limit of {} for a {} message",
                        h.payload_size, limit, MessageTypeName(h.type))));
  }
  return h;
}

Expected<MessageView> ParseMessage(std::span<const std::uint8_t> bytes, const WireLimits& limits) {
  auto h = ParseHeader(bytes, limits);
  if (!h) return Unexpected(h.error());
  const std::size_t size = MessageSize(h->payload_size);
  if (bytes.size() != size) {
    return Unexpected(Bad(ErrorCode::kCorrupt,
                          fmt::format("payload_size: {} but the message has {} payload bytes",
                                      h->payload_size, bytes.size() - kHeaderSize)));
  }
  const std::uint32_t crc = Crc32c(bytes.subspan(kHeaderSize), Crc32c(bytes.first(36)));
  if (crc != h->crc32c) {
    return Unexpected(
        Bad(ErrorCode::kCorrupt,
            fmt::format("crc32c: {:#010x} but the bytes give {:#010x}", h->crc32c, crc)));
  }
  return MessageView{*h, bytes.subspan(kHeaderSize)};
}

std::size_t WriteMessage(const MessageHeader& header, std::span<const std::uint8_t> payload,
                         std::span<std::uint8_t> out) {
  const std::size_t size = MessageSize(payload.size());
  if (out.size() < size || payload.size() > 0xFFFF'FFFFu) return 0;
  std::uint8_t* p = out.data();
  Store32(p, kWireMagic);
  p[4] = kWireVersion;
  p[5] = static_cast<std::uint8_t>(header.type);
  Store16(p + 6, header.flags);
  Store32(p + 8, header.stream_id);
  Store32(p + 12, header.sender_id);
  Store64(p + 16, header.sequence);
  Store64(p + 24, static_cast<std::uint64_t>(header.capture_time_ns));
  Store32(p + 32, static_cast<std::uint32_t>(payload.size()));
  if (!payload.empty()) std::memcpy(p + kHeaderSize, payload.data(), payload.size());
  const std::uint32_t crc = Crc32c(payload, Crc32c(std::span<const std::uint8_t>(p, 36)));
  Store32(p + 36, crc);
  return size;
}

void AppendMessage(const MessageHeader& header, std::span<const std::uint8_t> payload,
                   std::vector<std::uint8_t>& out) {
  const std::size_t at = out.size();
  out.resize(at + MessageSize(payload.size()));
  WriteMessage(header, payload, std::span<std::uint8_t>(out).subspan(at));
}

void StreamParser::Feed(std::span<const std::uint8_t> bytes) {
  // Drop what was returned already before growing (the buffer holds at most one partial message
  // beyond the unread ones).
  if (consumed_ > 0 && consumed_ == buffer_.size()) {
    buffer_.clear();
    consumed_ = 0;
  } else if (consumed_ > (64u << 10) && consumed_ * 2 > buffer_.size()) {
    buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(consumed_));
    consumed_ = 0;
  }
  buffer_.insert(buffer_.end(), bytes.begin(), bytes.end());
}

Expected<StreamParser::Result> StreamParser::Next() {
  const std::span<const std::uint8_t> rest =
      std::span<const std::uint8_t>(buffer_).subspan(consumed_);
  if (rest.size() < kHeaderSize) return Result{};
  auto h = ParseHeader(rest, limits_);
  if (!h) return Unexpected(h.error());
  const std::size_t size = MessageSize(h->payload_size);
  if (rest.size() < size) return Result{};
  auto m = ParseMessage(rest.first(size), limits_);
  if (!m) return Unexpected(m.error());
  consumed_ += size;
  return Result{true, *m};
}

}  // namespace telemesh::codec
