// The wire format (docs/wire-format.md): versioned, length-prefixed, checksummed messages. Every
// message is a 40-byte header and `payload_size` bytes; the same bytes travel in a TCP stream
// (messages back to back), a WebSocket binary message (one message each) and a file recording.
// Parsers distrust their input: every header field is validated before the payload is touched,
// and errors name the field and its value. No Asio here: the clang fuzz build compiles this.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::codec {

inline constexpr std::uint32_t kWireMagic = 0x4853'4D54;  // "TMSH" in little-endian bytes
inline constexpr std::uint8_t kWireVersion = 1;
inline constexpr std::size_t kHeaderSize = 40;

enum class MessageType : std::uint8_t {
  kHello = 1,       // client → relay, JSON: role, room, token, name, clock (first message)
  kWelcome = 2,     // relay → client, JSON: sender id, relay clock (clock offset estimate)
  kStreamInfo = 3,  // sender → relay → viewers, JSON: the stream's codec, rig, pose, tiers
  kMeshFrame = 4,   // sender → relay → viewers, binary: one encoded frame (codec/frame.hpp)
  kAudio = 5,       // sender → relay → viewers, binary: one Opus packet (codec/audio.hpp)
  kStats = 6,       // either way, JSON: throughput, queueing, clock samples
  kControl = 7,     // viewer → relay (→ sender), JSON: tier request, keyframe request
  kMapUpdate = 8,   // binary: a block or node delta of a map (reliable, in order)
  kBye = 9,         // either way, JSON: reason; the connection closes after it
  kError = 10,      // relay → client, JSON: why a request was refused
};
inline constexpr std::uint8_t kMaxMessageType = 10;
// "hello", "welcome", ...; "unknown" for a value outside the enum.
std::string_view MessageTypeName(MessageType type);

// Header flags.
inline constexpr std::uint16_t kFlagKeyframe = 1u << 0;  // decodable without earlier frames
inline constexpr std::uint16_t kFlagSnapshot = 1u << 1;  // map update: a full snapshot, not a delta
inline constexpr std::uint16_t kKnownFlags = kFlagKeyframe | kFlagSnapshot;

// The fixed header, little-endian on the wire in this order (offsets in bytes):
//   0 magic u32 · 4 version u8 · 5 type u8 · 6 flags u16 · 8 stream_id u32 · 12 sender_id u32 ·
//   16 sequence u64 · 24 capture_time_ns i64 · 32 payload_size u32 · 36 crc32c u32
// crc32c covers header bytes [0, 36) followed by the payload.
struct MessageHeader {
  MessageType type = MessageType::kHello;
  std::uint16_t flags = 0;
  std::uint32_t stream_id = 0;  // a sender's stream (a tier, the audio track) within its room
  std::uint32_t sender_id = 0;  // assigned by the relay (kWelcome); 0 from a client before that
  std::uint64_t sequence = 0;   // per stream and type, +1 per message
  std::int64_t capture_time_ns = 0;  // when the content was captured, on the sender's clock
  std::uint32_t payload_size = 0;
  std::uint32_t crc32c = 0;  // filled by the writer, checked by the parser
};

// Largest payloads a parser accepts: oversized messages are refused from their header alone,
// before any payload byte is buffered.
struct WireLimits {
  std::uint32_t max_payload = 16u << 20;       // mesh frames, map updates
  std::uint32_t max_json_payload = 64u << 10;  // the JSON messages (hello, stats, control, ...)
};

// A parsed message: the header and its payload, which points into the parsed bytes.
struct MessageView {
  MessageHeader header;
  std::span<const std::uint8_t> payload;
};

// CRC32C (Castagnoli), as iSCSI and ext4 use it; `crc` chains calls (start from 0).
std::uint32_t Crc32c(std::span<const std::uint8_t> bytes, std::uint32_t crc = 0);

// True for the types whose payload is a JSON object.
bool IsJsonType(MessageType type);

// Checks the 40 header bytes (magic, version, type, flags, payload size against the limits) and
// returns the header; the checksum is checked by ParseMessage, once the payload is there.
// kCorrupt / kUnsupported / kOutOfRange naming the field and value.
Expected<MessageHeader> ParseHeader(std::span<const std::uint8_t> bytes, const WireLimits& limits);

// Parses exactly one message that fills `bytes` (a WebSocket message, a datagram, a record):
// header, then the payload's size and checksum. The payload of a JSON type must be valid UTF-8
// JSON whose top level is an object (ParseJsonPayload checks it).
Expected<MessageView> ParseMessage(std::span<const std::uint8_t> bytes, const WireLimits& limits);

// Bytes of a message with `payload_size` bytes of payload.
constexpr std::size_t MessageSize(std::size_t payload_size) { return kHeaderSize + payload_size; }

// Writes header (with payload_size and crc32c computed here) and payload into `out`, which must
// hold MessageSize(payload.size()) bytes; returns the bytes written.
std::size_t WriteMessage(const MessageHeader& header, std::span<const std::uint8_t> payload,
                         std::span<std::uint8_t> out);
// The same, appended to `out` (which keeps its allocation from call to call).
void AppendMessage(const MessageHeader& header, std::span<const std::uint8_t> payload,
                   std::vector<std::uint8_t>& out);

// Splits a byte stream (TCP) into messages: Feed() what arrived, then call Next() until it
// returns no message. An error is final: the stream is corrupt and the connection must close.
class StreamParser {
 public:
  explicit StreamParser(WireLimits limits = {}) : limits_(limits) {}
  // Appends received bytes.
  void Feed(std::span<const std::uint8_t> bytes);
  // The next complete message (valid until the next Feed or Next), an empty view (payload empty,
  // `ready` false) when more bytes are needed, or the error.
  struct Result {
    bool ready = false;
    MessageView message;
  };
  Expected<Result> Next();
  // Bytes buffered but not yet returned as messages.
  std::size_t buffered() const { return buffer_.size() - consumed_; }

 private:
  WireLimits limits_;
  std::vector<std::uint8_t> buffer_;
  std::size_t consumed_ = 0;
};

}  // namespace telemesh::codec
