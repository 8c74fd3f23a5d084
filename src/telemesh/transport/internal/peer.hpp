// The relay's per-connection delivery state (docs/relay.md, "Delivery"): a bounded queue of shared
// immutable messages with the drop rules of each delivery class. No Asio: the rules are tested
// without sockets. Not a public header.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <set>
#include <vector>

namespace telemesh::transport::internal {

// How a message may be treated when a viewer's queue is full.
enum class Delivery : std::uint8_t {
  kAlways,    // StreamInfo, control, errors: always queued (small, needed to decode)
  kMesh,      // latest wins per stream; after a drop, nothing of that stream until a keyframe
  kAudio,     // dropped only when the queue is full
  kReliable,  // map updates: never dropped; overflow disconnects the viewer ("behind")
};

struct Queued {
  std::shared_ptr<const std::vector<std::uint8_t>> bytes;
  std::uint64_t stream_key = 0;  // sender id << 32 | stream id
  Delivery delivery = Delivery::kAlways;
};

// Throughput over windows of about a second.
struct RateMeter {
  std::int64_t window_start_ns = 0;
  std::uint64_t bytes = 0;
  double kbps = 0;
  void Roll(std::int64_t now) {
    const std::int64_t dt = now - window_start_ns;
    if (dt < 1'000'000'000) return;
    kbps = window_start_ns == 0 ? 0 : static_cast<double>(bytes) * 8e6 / static_cast<double>(dt);
    bytes = 0;
    window_start_ns = now;
  }
  void Add(std::size_t n, std::int64_t now) {
    Roll(now);
    bytes += n;
  }
};

enum class EnqueueResult : std::uint8_t { kQueued, kDropped, kBehind };

// A bounded queue; not thread-safe by itself (the relay holds the peer's mutex around it).
class DeliveryQueue {
 public:
  DeliveryQueue(std::size_t max_bytes, std::size_t max_messages)
      : max_bytes_(max_bytes), max_messages_(max_messages) {}

  // Applies the class's rule. `keyframe`: the mesh frame decodes without earlier ones.
  EnqueueResult Push(Queued q, bool keyframe);
  bool Pop(Queued& out);
  // Marks a stream as needing a keyframe (a tier switch starts on a keyframe too).
  void WaitForKeyframe(std::uint64_t stream_key) { waiting_keyframe_.insert(stream_key); }
  void Clear();

  std::size_t bytes() const { return bytes_; }
  std::size_t size() const { return queue_.size(); }
  std::uint64_t dropped_frames() const { return dropped_frames_; }
  std::uint64_t dropped_audio() const { return dropped_audio_; }

 private:
  bool Fits(std::size_t n) const {
    return queue_.size() < max_messages_ && bytes_ + n <= max_bytes_;
  }
  void DropStream(std::uint64_t stream_key);

  std::size_t max_bytes_;
  std::size_t max_messages_;
  std::deque<Queued> queue_;
  std::size_t bytes_ = 0;
  std::set<std::uint64_t> waiting_keyframe_;
  std::uint64_t dropped_frames_ = 0;
  std::uint64_t dropped_audio_ = 0;
};

}  // namespace telemesh::transport::internal
