#include "telemesh/transport/internal/peer.hpp"

namespace telemesh::transport::internal {

void DeliveryQueue::DropStream(std::uint64_t stream_key) {
  // Every queued frame of the stream goes: the later ones depend on the oldest (delta frames), so
  // once it is gone they cannot be decoded either.
  std::deque<Queued> kept;
  for (Queued& q : queue_) {
    if (q.delivery == Delivery::kMesh && q.stream_key == stream_key) {
      bytes_ -= q.bytes->size();
      ++dropped_frames_;
    } else {
      kept.push_back(std::move(q));
    }
  }
  queue_.swap(kept);
  waiting_keyframe_.insert(stream_key);
}

EnqueueResult DeliveryQueue::Push(Queued q, bool keyframe) {
  const std::size_t n = q.bytes->size();
  switch (q.delivery) {
    case Delivery::kAlways:
      break;
    case Delivery::kAudio:
      if (!Fits(n)) {
        ++dropped_audio_;
        return EnqueueResult::kDropped;
      }
      break;
    case Delivery::kReliable:
      if (!Fits(n)) return EnqueueResult::kBehind;
      break;
    case Delivery::kMesh: {
      auto waiting = waiting_keyframe_.find(q.stream_key);
      if (waiting != waiting_keyframe_.end()) {
        if (!keyframe) {
          ++dropped_frames_;
          return EnqueueResult::kDropped;
        }
      }
      if (!Fits(n)) {
        // Latest wins: the stream's queued frames make room for the newest, which is only
        // useful when it decodes on its own.
        DropStream(q.stream_key);
        if (!keyframe || !Fits(n)) {
          ++dropped_frames_;
          return EnqueueResult::kDropped;
        }
      }
      waiting_keyframe_.erase(q.stream_key);
      break;
    }
  }
  bytes_ += n;
  queue_.push_back(std::move(q));
  return EnqueueResult::kQueued;
}

bool DeliveryQueue::Pop(Queued& out) {
  if (queue_.empty()) return false;
  out = std::move(queue_.front());
  queue_.pop_front();
  bytes_ -= out.bytes->size();
  return true;
}

void DeliveryQueue::Clear() {
  queue_.clear();
  bytes_ = 0;
}

}  // namespace telemesh::transport::internal
