// The JSON messages of the wire format (docs/wire-format.md): typed structs, each written to and
// parsed from its message's payload. Parsing validates every field (type, range, length) and the
// error names the message, the field and the value; unknown fields are ignored (a newer peer may
// add some), missing optional ones take the defaults below.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "telemesh/codec/wire.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::codec {

enum class Role : std::uint8_t { kPublisher, kViewer };

// Longest room name, token, client name and free text a message may carry.
inline constexpr std::size_t kMaxNameLength = 64;
inline constexpr std::size_t kMaxTokenLength = 256;
inline constexpr std::size_t kMaxTextLength = 1024;

// First message of every connection. A room name is 1-64 characters of [A-Za-z0-9_.-].
struct Hello {
  Role role = Role::kViewer;
  std::string room;
  std::string token;  // the room's publish or subscribe token; may be empty when the room has none
  std::string name;   // the client's name for status pages and logs (never the token)
  std::int64_t client_time_ns = 0;  // the client's clock when it sent the hello
  // Viewers: the highest bitrate the viewer wants (0 = no limit) and whether it decodes nothing
  // but measures (load tests).
  std::uint32_t max_kbps = 0;
};

// The relay's answer to a hello: the client's id in the room and a clock sample. With the hello's
// client time t0, the relay's receive and send times t1, t2 and the client's receive time t3, the
// client's offset to the relay clock is ((t1 - t0) + (t2 - t3)) / 2.
struct Welcome {
  std::uint32_t client_id = 0;
  std::int64_t client_time_ns = 0;  // t0, echoed
  std::int64_t relay_receive_ns = 0;
  std::int64_t relay_send_ns = 0;
};

// What a sender's stream carries, sent before its first frame and forwarded to every viewer
// (again to each new viewer). Viewers need it to decode: the rig (receiver-side UVs) and where
// the sender's rig sits in the room's world frame (several senders in one room, seed 001).
struct StreamInfo {
  std::uint32_t stream_id = 0;
  std::string kind = "mesh";  // "mesh" or "audio"
  std::string geometry;       // mesh: the geometry backend's name (codec/mesh_codec.hpp)
  std::string appearance;     // mesh: "none", "vertex" or "views"
  std::uint32_t tier = 0;     // 0 is the best; higher tiers are smaller
  float voxel_m = 0;          // mesh: the reconstruction's voxel size
  std::optional<Rig> rig;     // mesh with views: the cameras (rig JSON, io/rig_json.hpp)
  Transform3d T_room_rig = Transform3d::Identity();  // the rig's pose in the room
  std::uint32_t sample_rate = 0;                     // audio
  std::uint32_t channels = 0;                        // audio
  std::uint32_t frame_ms = 0;                        // audio: packet duration
};

// Periodic report. From a sender: what it sends; from the relay to a sender: what it sees (the
// viewers' best tier, throughput); clock samples refine the offset estimate like a hello.
struct Stats {
  std::int64_t client_time_ns = 0;
  std::int64_t relay_receive_ns = 0;  // relay → client: t1 and t2 of the client's last stats
  std::int64_t relay_send_ns = 0;
  std::int64_t echo_client_time_ns = 0;
  double kbps = 0;      // the sender's or viewer's measured throughput
  double frame_ms = 0;  // sender: median frame time
  std::uint32_t tier = 0;
  std::uint32_t dropped = 0;      // frames dropped (viewer queue, sender skipped)
  std::uint32_t queued = 0;       // messages waiting in the sender's or viewer's queue
  std::uint32_t viewers = 0;      // relay → sender: viewers in the room
  std::uint32_t wanted_tier = 0;  // relay → sender: the best tier any viewer's link holds
};

// A viewer's request: "tier" (receive this tier or a smaller one), "keyframe" (the next frame of
// every stream whole), "bitrate" (cap, in kbit/s).
struct Control {
  std::string action;
  std::uint32_t tier = 0;
  std::uint32_t max_kbps = 0;
};

struct Bye {
  std::string reason;
};

// The relay refusing something; `code` is a word ("auth", "limit", "protocol", "room").
struct ErrorMessage {
  std::string code;
  std::string message;
};

// Payloads (JSON text) of each message.
std::vector<std::uint8_t> ToPayload(const Hello& m);
std::vector<std::uint8_t> ToPayload(const Welcome& m);
std::vector<std::uint8_t> ToPayload(const StreamInfo& m);
std::vector<std::uint8_t> ToPayload(const Stats& m);
std::vector<std::uint8_t> ToPayload(const Control& m);
std::vector<std::uint8_t> ToPayload(const Bye& m);
std::vector<std::uint8_t> ToPayload(const ErrorMessage& m);

Expected<Hello> ParseHello(std::span<const std::uint8_t> payload);
Expected<Welcome> ParseWelcome(std::span<const std::uint8_t> payload);
Expected<StreamInfo> ParseStreamInfo(std::span<const std::uint8_t> payload);
Expected<Stats> ParseStats(std::span<const std::uint8_t> payload);
Expected<Control> ParseControl(std::span<const std::uint8_t> payload);
Expected<Bye> ParseBye(std::span<const std::uint8_t> payload);
Expected<ErrorMessage> ParseErrorMessage(std::span<const std::uint8_t> payload);

// True for a valid room name (1-64 of [A-Za-z0-9_.-]).
bool IsValidRoomName(std::string_view room);

// A whole message (header + JSON payload) of type `type` in one buffer.
template <typename M>
std::vector<std::uint8_t> MakeJsonMessage(MessageType type, const M& m,
                                          const MessageHeader& base = {}) {
  MessageHeader h = base;
  h.type = type;
  std::vector<std::uint8_t> out;
  AppendMessage(h, ToPayload(m), out);
  return out;
}

}  // namespace telemesh::codec
