// The live stream's two ends without the network: frame sets through StreamSender, the wire
// messages through StreamReceiver, and the decoded meshes against what the sender reconstructed.
#include "telemesh/pipeline/stream.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "telemesh/sim/studio.hpp"

namespace telemesh::pipeline {
namespace {

class StreamEnds : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    pool_ = new Parallel(2);
    sim::StudioConfig cfg;
    cfg.color = sim::ColorMode::kRegistered;  // small colour images keep the test quick
    auto studio = sim::Studio::Create(cfg, *pool_);
    ASSERT_TRUE(studio) << studio.error().message;
    studio_ = studio->release();
    set_ = new FrameSet;
    ASSERT_TRUE(studio_->Render(20, *pool_, *set_));
  }
  static void TearDownTestSuite() {
    delete set_;
    delete studio_;
    delete pool_;
  }
  static Parallel* pool_;
  static sim::Studio* studio_;
  static FrameSet* set_;
};
Parallel* StreamEnds::pool_ = nullptr;
sim::Studio* StreamEnds::studio_ = nullptr;
FrameSet* StreamEnds::set_ = nullptr;

codec::MessageView View(const SharedMessage& m) {
  auto v = codec::ParseMessage(*m, {});
  EXPECT_TRUE(v) << v.error().message;
  return v.value_or(codec::MessageView{});
}

TEST_F(StreamEnds, DecodedMeshesAreTheSendersInTheRoomFrame) {
  SenderConfig config;
  config.tiers = ParseTiers("medium,minimal").value();
  config.tiers[1].texture = false;  // a tier with vertex colours
  config.T_room_rig =
      Transform3d::FromAxisAngle(Eigen::Vector3d::UnitZ(), M_PI / 2, Eigen::Vector3d(1, 2, 0));
  StreamSender sender(studio_->rig(), config);
  sender.SetSenderId(7);
  StreamReceiver receiver;
  ReceivedFrame got;
  for (const SharedMessage& m : sender.StreamInfoMessages()) {
    auto r = receiver.OnMessage(View(m), got);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_FALSE(*r);
  }
  ASSERT_NE(receiver.info(7, TierStreamId(0)), nullptr);
  EXPECT_EQ(receiver.info(7, TierStreamId(0))->appearance, "views");
  EXPECT_EQ(receiver.info(7, TierStreamId(1))->appearance, "vertex");

  SenderFrame frame;
  ASSERT_TRUE(sender.Process(*set_, *pool_, 123456789, {}, frame));
  ASSERT_EQ(frame.messages.size(), 2u);  // the best tier and the next one
  for (std::size_t i = 0; i < 2; ++i) {
    const codec::MessageView v = View(frame.messages[i]);
    EXPECT_EQ(v.header.type, codec::MessageType::kMeshFrame);
    EXPECT_EQ(v.header.sender_id, 7u);
    EXPECT_EQ(v.header.stream_id, TierStreamId(static_cast<std::uint32_t>(i)));
    EXPECT_EQ(v.header.capture_time_ns, 123456789);
    EXPECT_TRUE(v.header.flags & codec::kFlagKeyframe);
    auto r = receiver.OnMessage(v, got);
    ASSERT_TRUE(r) << r.error().message;
    ASSERT_TRUE(*r);
    const std::uint32_t tier = static_cast<std::uint32_t>(i);
    EXPECT_EQ(got.tier, tier);
    const CaptureResult* sent = sender.last_result(tier);
    ASSERT_NE(sent, nullptr);
    const TriangleMesh& a = sent->mesh;
    const TriangleMesh& b = got.frame.mesh;
    ASSERT_GT(a.num_triangles(), 1000u);
    EXPECT_EQ(b.num_triangles(), a.num_triangles());
    ASSERT_EQ(b.normals.size(), b.positions.size());
    // Every vertex where the sender had it, moved into the room, within the quantization.
    const std::span<const std::uint32_t> remap = sender.last_remap(tier);
    ASSERT_EQ(remap.size(), a.num_vertices());
    const Eigen::Vector3f extent = a.Bounds().Size();
    const int bits = config.tiers[tier].position_bits;
    const float bound =
        extent.maxCoeff() / static_cast<float>((1 << bits) - 1) / 2 * std::sqrt(3.0f);
    const Transform3f T = config.T_room_rig.cast<float>();
    float worst = 0, worst_uv = 0;
    for (std::size_t k = 0; k < remap.size(); ++k) {
      if (remap[k] == ~0u) continue;
      worst = std::max(worst, (T * a.positions[k] - b.positions[remap[k]]).norm());
      if (!a.uvs.empty()) {
        worst_uv = std::max(worst_uv, (a.uvs[k] - b.uvs[remap[k]]).cwiseAbs().maxCoeff());
      }
    }
    EXPECT_LE(worst, bound * 1.01f + 1e-6f) << "tier " << tier;
    if (tier == 0) {
      // Views: the receiver recomputes the UVs from the quantized positions and the rig; they land
      // within a texel of the sender's (a texel of the full-size texture is 1/3840 wide).
      ASSERT_EQ(b.uvs.size(), b.positions.size());
      EXPECT_LT(worst_uv, 2e-3f);
      // The texture at half resolution (the medium tier), with pixels only in its crops.
      EXPECT_EQ(got.frame.texture.width(), (sent->texture.width() + 1) / 2);
      EXPECT_FALSE(got.frame.regions.empty());
    } else {
      EXPECT_TRUE(b.uvs.empty());
      EXPECT_EQ(b.colors.size(), b.positions.size());
    }
  }
  // Sequence numbers count per tier.
  ASSERT_TRUE(sender.Process(*set_, *pool_, 2, {}, frame));
  EXPECT_EQ(View(frame.messages[0]).header.sequence, 1u);
}

TEST_F(StreamEnds, ReceiverRefusalsNameSenderAndStream) {
  SenderConfig config;
  config.tiers = ParseTiers("minimal").value();
  StreamSender sender(studio_->rig(), config);
  sender.SetSenderId(3);
  SenderFrame frame;
  ASSERT_TRUE(sender.Process(*set_, *pool_, 0, {}, frame));
  StreamReceiver receiver;
  ReceivedFrame got;
  auto early = receiver.OnMessage(View(frame.messages[0]), got);
  ASSERT_FALSE(early);
  EXPECT_EQ(early.error().code, ErrorCode::kNotFound);
  EXPECT_EQ(early.error().message, "sender 3 stream 1: a mesh frame before its stream info");
  ASSERT_TRUE(receiver.OnMessage(View(sender.StreamInfoMessages()[0]), got));
  // A payload cut short: the decoder's error, with the sender and stream in front.
  codec::MessageView cut = View(frame.messages[0]);
  cut.payload = cut.payload.first(cut.payload.size() / 2);
  auto bad = receiver.OnMessage(cut, got);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message.rfind("sender 3 stream 1: ", 0), 0u) << bad.error().message;
}

}  // namespace
}  // namespace telemesh::pipeline
