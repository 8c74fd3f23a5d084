#include "telemesh/pipeline/stream.hpp"

#include <chrono>

#include <fmt/format.h>

#include "telemesh/texture/view_texture.hpp"

namespace telemesh::pipeline {
namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

}  // namespace

SharedMessage MakeMessage(const codec::MessageHeader& header,
                          std::span<const std::uint8_t> payload) {
  auto bytes = std::make_shared<std::vector<std::uint8_t>>(codec::MessageSize(payload.size()));
  codec::WriteMessage(header, payload, *bytes);
  return bytes;
}

struct StreamSender::Tier {
  std::unique_ptr<CapturePipeline> capture;
  CaptureResult result;
  codec::FrameEncoder encoder;
  std::vector<std::uint8_t> payload;
  ColorImage scaled;
  std::vector<texture::PixelRect> rects;
  std::vector<codec::TextureRegion> regions;
  std::uint64_t sequence = 0;
  bool encoded = false;
};

StreamSender::StreamSender(const Rig& rig, SenderConfig config)
    : rig_(rig), config_(std::move(config)), controller_(config_.tiers.size(), config_.control) {
  if (config_.tiers.empty()) config_.tiers = DefaultTiers();
  for (std::size_t t = 0; t < config_.tiers.size(); ++t)
    tier_state_.push_back(std::make_unique<Tier>());
}

StreamSender::~StreamSender() = default;

std::vector<SharedMessage> StreamSender::StreamInfoMessages() const {
  std::vector<SharedMessage> out;
  for (std::uint32_t t = 0; t < config_.tiers.size(); ++t) {
    const StreamTier& tier = config_.tiers[t];
    codec::StreamInfo info;
    info.stream_id = TierStreamId(t);
    info.kind = "mesh";
    info.geometry = std::string(codec::GeometryBackendName(config_.backend));
    info.appearance = tier.texture ? "views" : "vertex";
    info.tier = t;
    info.voxel_m = tier.voxel_m;
    if (tier.texture) info.rig = rig_;
    info.T_room_rig = config_.T_room_rig;
    codec::MessageHeader h;
    h.type = codec::MessageType::kStreamInfo;
    h.stream_id = info.stream_id;
    h.sender_id = sender_id_;
    out.push_back(MakeMessage(h, codec::ToPayload(info)));
  }
  return out;
}

const CaptureResult* StreamSender::last_result(std::uint32_t tier) const {
  if (tier >= tier_state_.size() || !tier_state_[tier]->encoded) return nullptr;
  return &tier_state_[tier]->result;
}

std::span<const std::uint32_t> StreamSender::last_remap(std::uint32_t tier) const {
  if (tier >= tier_state_.size() || !tier_state_[tier]->encoded) return {};
  return tier_state_[tier]->encoder.remap();
}

const ColorImage* StreamSender::last_texture(std::uint32_t tier) const {
  if (tier >= tier_state_.size() || !tier_state_[tier]->encoded) return nullptr;
  const Tier& s = *tier_state_[tier];
  if (s.regions.empty()) return nullptr;
  return config_.tiers[tier].texture_scale > 1 ? &s.scaled : &s.result.texture;
}

Status StreamSender::ProcessTier(std::uint32_t t, const FrameSet& set, const Parallel& pool,
                                 std::int64_t capture_time_ns, SharedMessage& message,
                                 SenderTierStats& stats) {
  if (t >= config_.tiers.size()) {
    return Unexpected(ErrorCode::kInvalidArgument,
                      fmt::format("tier {}: the ladder has {}", t, config_.tiers.size()));
  }
  const StreamTier& tier = config_.tiers[t];
  Tier& s = *tier_state_[t];
  if (!s.capture) {
    CaptureConfig c = config_.capture;
    c.voxel_m = tier.voxel_m;
    c.cleanup.target_triangles = tier.target_triangles;
    c.cleanup.sloppy_decimation =
        true;  // the live budget: edge collapse of a 5 mm mesh takes ~70 ms
    c.texture.mode = tier.texture ? texture::TextureMode::kViews : texture::TextureMode::kVertex;
    s.capture = std::make_unique<CapturePipeline>(rig_, c);
  }
  stats = {};
  stats.tier = t;
  s.capture->Process(set, pool, s.result, set.T_world_rig_gt.value_or(Transform3d::Identity()));
  stats.capture_ms = s.result.times.total_ms();
  stats.triangles = s.result.mesh.num_triangles();

  const auto t_encode = Clock::now();
  codec::FrameConfig fc;
  fc.geometry.backend = config_.backend;
  fc.geometry.position_bits = tier.position_bits;
  fc.jpeg_quality = tier.jpeg_quality;
  fc.send_uvs = config_.send_uvs;
  const bool views =
      s.result.texturing.mode == texture::TextureMode::kViews && !s.result.texture.empty();
  fc.appearance = views ? codec::Appearance::kViews
                        : (s.result.mesh.colors.empty() ? codec::Appearance::kNone
                                                        : codec::Appearance::kVertex);
  ImageView<const Rgb8> image;
  s.regions.clear();
  if (views) {
    const int factor = std::max(tier.texture_scale, 1);
    texture::CropRectsInTexture(s.result.texturing.views.crops, s.capture->tile_layout(), factor,
                                s.rects);
    if (factor > 1) {
      texture::DownsampleTexture(s.result.texture, factor, s.rects, s.scaled);
      image = s.scaled.view();
    } else {
      image = s.result.texture.view();
    }
    for (std::size_t i = 0; i < s.rects.size(); ++i) {
      // Inside the (scaled) texture, non-empty.
      const texture::PixelRect& r = s.rects[i];
      const int x1 = std::min(r.x1, image.width()), y1 = std::min(r.y1, image.height());
      if (x1 <= r.x0 || y1 <= r.y0) continue;
      s.regions.push_back(
          {s.result.texturing.views.crops[i].camera, r.x0, r.y0, x1 - r.x0, y1 - r.y0});
    }
  }
  auto sizes = s.encoder.Encode(s.result.mesh, image, s.regions, fc, s.payload);
  if (!sizes) return Unexpected(sizes.error().WithContext(fmt::format("tier {}", tier.name)));
  codec::MessageHeader h;
  h.type = codec::MessageType::kMeshFrame;
  h.flags = codec::kFlagKeyframe;
  h.stream_id = TierStreamId(t);
  h.sender_id = sender_id_;
  h.sequence = s.sequence++;
  h.capture_time_ns = capture_time_ns;
  message = MakeMessage(h, s.payload);
  stats.encode_ms = MsSince(t_encode);
  stats.bytes = message->size();
  controller_.Observe(t, stats.bytes, stats.capture_ms + stats.encode_ms);
  s.encoded = true;
  return {};
}

Status StreamSender::Process(const FrameSet& set, const Parallel& pool,
                             std::int64_t capture_time_ns, const TierFeedback& feedback,
                             SenderFrame& out) {
  const auto t_start = Clock::now();
  out.messages.clear();
  out.tiers.clear();
  for (const std::uint32_t t : controller_.Choose(feedback)) {
    SharedMessage message;
    SenderTierStats stats;
    if (auto st = ProcessTier(t, set, pool, capture_time_ns, message, stats); !st) return st;
    out.messages.push_back(std::move(message));
    out.tiers.push_back(stats);
  }
  out.total_ms = MsSince(t_start);
  return {};
}

struct StreamReceiver::Stream {
  codec::StreamInfo info;
  std::vector<texture::UvCamera> cameras;
  bool moved = false;  // T_room_rig is not the identity
};

const codec::StreamInfo* StreamReceiver::info(std::uint32_t sender_id,
                                              std::uint32_t stream_id) const {
  auto it = streams_.find({sender_id, stream_id});
  return it == streams_.end() ? nullptr : &it->second->info;
}

Expected<bool> StreamReceiver::OnMessage(const codec::MessageView& message, ReceivedFrame& out) {
  const codec::MessageHeader& h = message.header;
  if (h.type == codec::MessageType::kStreamInfo) {
    auto info = codec::ParseStreamInfo(message.payload);
    if (!info) return Unexpected(info.error().WithContext(fmt::format("sender {}", h.sender_id)));
    auto s = std::make_shared<Stream>();
    s->info = std::move(*info);
    if (s->info.rig) s->cameras = texture::UvCamerasFromRig(*s->info.rig);
    s->moved = !s->info.T_room_rig.ToMatrix().isIdentity(0.0);
    streams_[{h.sender_id, s->info.stream_id}] = std::move(s);
    return false;
  }
  if (h.type != codec::MessageType::kMeshFrame) return false;
  auto it = streams_.find({h.sender_id, h.stream_id});
  if (it == streams_.end()) {
    return Unexpected(ErrorCode::kNotFound,
                      fmt::format("sender {} stream {}: a mesh frame before its stream info",
                                  h.sender_id, h.stream_id));
  }
  const Stream& s = *it->second;
  const auto t0 = Clock::now();
  if (auto st = decoder_.Decode(message.payload, out.frame); !st) {
    return Unexpected(
        st.error().WithContext(fmt::format("sender {} stream {}", h.sender_id, h.stream_id)));
  }
  TriangleMesh& mesh = out.frame.mesh;
  if (out.frame.appearance == codec::Appearance::kViews && !out.frame.uvs_sent) {
    if (auto st = texture::ComputeReceiverUvs(mesh, s.cameras); !st) {
      return Unexpected(
          st.error().WithContext(fmt::format("sender {} stream {}", h.sender_id, h.stream_id)));
    }
  }
  if (s.moved) mesh.Transform(s.info.T_room_rig.cast<float>());
  mesh.ComputeVertexNormals();
  out.decode_ms = MsSince(t0);
  out.sender_id = h.sender_id;
  out.stream_id = h.stream_id;
  out.tier = s.info.tier;
  out.sequence = h.sequence;
  out.capture_time_ns = h.capture_time_ns;
  return true;
}

}  // namespace telemesh::pipeline
