// The live stream's two ends without the network (docs/streaming.md): StreamSender turns frame
// sets into wire messages (capture, texture and codec per tier), StreamReceiver turns wire
// messages back into meshes in the room's frame. The transport stage carries the bytes between.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <vector>

#include "telemesh/codec/frame.hpp"
#include "telemesh/codec/messages.hpp"
#include "telemesh/codec/wire.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/pipeline/stream_tiers.hpp"

namespace telemesh::pipeline {

using SharedMessage = std::shared_ptr<const std::vector<std::uint8_t>>;
// One whole wire message (header with its checksum, then the payload) in a buffer of its own.
SharedMessage MakeMessage(const codec::MessageHeader& header,
                          std::span<const std::uint8_t> payload);

// A mesh stream's stream_id is its tier + 1; the audio stream's is kAudioStreamId.
inline constexpr std::uint32_t kAudioStreamId = 100;
constexpr std::uint32_t TierStreamId(std::uint32_t tier) { return tier + 1; }

struct SenderConfig {
  // The reconstruction every tier shares; each tier sets its voxel size, decimation and texture.
  CaptureConfig capture;
  std::vector<StreamTier> tiers = DefaultTiers();
  TierControllerConfig control;
  codec::GeometryBackend backend = codec::GeometryBackend::kMeshopt;
  bool send_uvs = false;  // views: send UVs instead of letting receivers recompute them
  Transform3d T_room_rig = Transform3d::Identity();  // where the rig stands in the room
};

struct SenderTierStats {
  std::uint32_t tier = 0;
  double capture_ms = 0;  // reconstruction and texture (CaptureResult::times)
  double encode_ms = 0;   // texture downsampling and the frame codec
  std::size_t bytes = 0;  // the wire message
  std::size_t triangles = 0;
};

struct SenderFrame {
  std::vector<SharedMessage> messages;  // one mesh frame per encoded tier, best first
  std::vector<SenderTierStats> tiers;
  double total_ms = 0;  // the whole Process call
};

// Thread-safety: one Process at a time (it runs in parallel on the pool it is given).
class StreamSender {
 public:
  StreamSender(const Rig& rig, SenderConfig config);
  ~StreamSender();

  // The client id the relay gave this sender (stamped into every header from then on).
  void SetSenderId(std::uint32_t id) { sender_id_ = id; }
  // One stream info message per tier; send them first, and again when the relay asks.
  std::vector<SharedMessage> StreamInfoMessages() const;
  const std::vector<StreamTier>& tiers() const { return config_.tiers; }
  TierController& controller() { return controller_; }

  // Reconstructs, textures and encodes `set` in the tiers the controller picks for `feedback`
  // (at most two); `capture_time_ns` is the set's capture time on this host's clock.
  Status Process(const FrameSet& set, const Parallel& pool, std::int64_t capture_time_ns,
                 const TierFeedback& feedback, SenderFrame& out);
  // One tier of Process: reconstructs, textures and encodes `set` as that tier's next message.
  Status ProcessTier(std::uint32_t tier, const FrameSet& set, const Parallel& pool,
                     std::int64_t capture_time_ns, SharedMessage& message, SenderTierStats& stats);
  // The last reconstruction of a tier (after it was encoded), e.g. to score it, and where each of
  // its vertices went in the encoded frame (codec::FrameEncoder::remap).
  const CaptureResult* last_result(std::uint32_t tier) const;
  std::span<const std::uint32_t> last_remap(std::uint32_t tier) const;
  // The texture a tier's last frame sent its crops from (downsampled for tiers that scale it);
  // nullptr without one.
  const ColorImage* last_texture(std::uint32_t tier) const;

 private:
  struct Tier;
  Rig rig_;
  SenderConfig config_;
  TierController controller_;
  std::vector<std::unique_ptr<Tier>> tier_state_;
  std::uint32_t sender_id_ = 0;
};

// One decoded mesh frame, in the room's frame (the sender's T_room_rig applied).
struct ReceivedFrame {
  std::uint32_t sender_id = 0;
  std::uint32_t stream_id = 0;
  std::uint32_t tier = 0;
  std::uint64_t sequence = 0;
  std::int64_t capture_time_ns = 0;  // on the relay's clock when it came through a relay
  codec::DecodedFrame frame;         // mesh with normals (and UVs for views), the texture
  double decode_ms = 0;              // frame codec, normals and receiver UVs
};

// Keeps each stream's description and decodes its frames. Thread-safety: one caller.
class StreamReceiver {
 public:
  // A stream info message's payload, a mesh frame, anything else (ignored: false). A decoded mesh
  // frame fills `out` and returns true. Errors name the sender and stream; a frame of a stream
  // whose description has not arrived is an error too (kNotFound).
  Expected<bool> OnMessage(const codec::MessageView& message, ReceivedFrame& out);
  // The description of a sender's stream, or nullptr.
  const codec::StreamInfo* info(std::uint32_t sender_id, std::uint32_t stream_id) const;

 private:
  struct Stream;
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::shared_ptr<Stream>> streams_;
  codec::FrameDecoder decoder_;
};

}  // namespace telemesh::pipeline
