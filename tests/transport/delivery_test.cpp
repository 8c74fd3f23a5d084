// The relay's delivery rules (docs/relay.md, "Delivery classes"), without sockets.
#include <gtest/gtest.h>

#include "telemesh/transport/internal/peer.hpp"

namespace telemesh::transport::internal {
namespace {

Queued Msg(std::size_t bytes, std::uint64_t key, Delivery d, std::uint8_t tag = 0) {
  return Queued{std::make_shared<const std::vector<std::uint8_t>>(bytes, tag), key, d};
}

std::vector<std::uint8_t> Drain(DeliveryQueue& q) {
  std::vector<std::uint8_t> tags;
  Queued out;
  while (q.Pop(out)) tags.push_back(out.bytes->front());
  return tags;
}

TEST(DeliveryQueue, MeshLatestWinsAndWaitsForKeyframe) {
  DeliveryQueue q(/*max_bytes=*/300, /*max_messages=*/100);
  EXPECT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 1), true), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 2), false), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(100, 2, Delivery::kMesh, 3), true), EnqueueResult::kQueued);
  // Full: stream 1's queued frames go; the new delta cannot decode without them.
  EXPECT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 4), false), EnqueueResult::kDropped);
  EXPECT_EQ(q.dropped_frames(), 3u);
  EXPECT_EQ(q.bytes(), 100u);
  // Nothing of stream 1 until a keyframe, even with room.
  EXPECT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 5), false), EnqueueResult::kDropped);
  EXPECT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 6), true), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 7), false), EnqueueResult::kQueued);
  EXPECT_EQ(Drain(q), (std::vector<std::uint8_t>{3, 6, 7}));
}

TEST(DeliveryQueue, FullQueueKeepsTheNewKeyframe) {
  DeliveryQueue q(250, 100);
  ASSERT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 1), true), EnqueueResult::kQueued);
  ASSERT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 2), false), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(100, 1, Delivery::kMesh, 3), true), EnqueueResult::kQueued);
  EXPECT_EQ(Drain(q), (std::vector<std::uint8_t>{3}));
  EXPECT_EQ(q.dropped_frames(), 2u);
}

TEST(DeliveryQueue, AudioDroppedOnlyWhenFullAndStreamInfoAlways) {
  DeliveryQueue q(1000, 2);
  EXPECT_EQ(q.Push(Msg(10, 5, Delivery::kAudio, 1), false), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(10, 5, Delivery::kAudio, 2), false), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(10, 5, Delivery::kAudio, 3), false), EnqueueResult::kDropped);
  EXPECT_EQ(q.dropped_audio(), 1u);
  EXPECT_EQ(q.Push(Msg(10, 5, Delivery::kAlways, 4), false), EnqueueResult::kQueued);
  EXPECT_EQ(Drain(q), (std::vector<std::uint8_t>{1, 2, 4}));
}

TEST(DeliveryQueue, MapUpdatesNeverDroppedOverflowIsBehind) {
  DeliveryQueue q(250, 100);
  EXPECT_EQ(q.Push(Msg(100, 7, Delivery::kReliable, 1), false), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(100, 7, Delivery::kReliable, 2), false), EnqueueResult::kQueued);
  EXPECT_EQ(q.Push(Msg(100, 7, Delivery::kReliable, 3), false), EnqueueResult::kBehind);
  EXPECT_EQ(q.dropped_frames(), 0u);
  EXPECT_EQ(Drain(q), (std::vector<std::uint8_t>{1, 2}));
}

}  // namespace
}  // namespace telemesh::transport::internal
