#include "telemesh/pipeline/scan_publisher.hpp"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <thread>

#include <fmt/format.h>

#include "telemesh/codec/map_update.hpp"
#include "telemesh/codec/messages.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/transport/client.hpp"
#include "telemesh/transport/clock.hpp"
#include "telemesh/transport/relay.hpp"

namespace telemesh::pipeline {
namespace {

using Clock = std::chrono::steady_clock;
using Bytes = std::vector<std::uint8_t>;
using codec::MapBlockKey;

constexpr std::uint32_t kMapStream = 1;
constexpr std::uint32_t kStateStream = 2;
constexpr std::size_t kMaxTrajectoryPoints = 4096;

MapBlockKey KeyOf(fusion::BlockIndex b) { return {b.x, b.y, b.z}; }

std::string RandomToken() {
  std::random_device rd;
  std::string t;
  const char* digits = "0123456789abcdef";
  for (int i = 0; i < 24; ++i) t += digits[rd() % 16];
  return t;
}

// The viewer's room is y-up; the scan's map frame is whatever the first pose makes it (a dataset's
// camera frame, the simulator's z-up world). The room's up is the first camera's up (-y of the
// camera: a hand-held camera starts about level), its forward the camera's view turned level, and
// the first camera stands 1.5 m above the room's origin.
Transform3d RoomFromFirstPose(const Transform3d& T_world_cam) {
  const Eigen::Vector3d up = (T_world_cam.R * Eigen::Vector3d(0, -1, 0)).normalized();
  Eigen::Vector3d forward = T_world_cam.R * Eigen::Vector3d(0, 0, 1);
  forward -= forward.dot(up) * up;
  if (forward.norm() < 1e-6) forward = up.unitOrthogonal();
  forward.normalize();
  Eigen::Matrix3d R_room_world;
  const Eigen::Vector3d z = -forward;  // the camera looks away from a viewer at +z
  R_room_world.row(0) = up.cross(z).transpose();
  R_room_world.row(1) = up.transpose();
  R_room_world.row(2) = z.transpose();
  const Eigen::Vector3d t = Eigen::Vector3d(0, 1.5, 0) - R_room_world * T_world_cam.t;
  return Transform3d::FromRt(R_room_world, t);
}

// A colour image decimated by an integer step to at most `max_width` pixels wide.
void Decimate(const ColorImage& in, int max_width, ColorImage& out) {
  const int step = std::max(1, (in.width() + max_width - 1) / std::max(1, max_width));
  out.Resize(in.width() / step, in.height() / step);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) out(x, y) = in(x * step, y * step);
}

struct PendingBlock {
  std::uint64_t version = 0;
  std::optional<TriangleMesh> mesh;  // empty: removed
};

struct PendingState {
  codec::ScanState state;
  std::optional<ColorImage> image;
};

}  // namespace

struct ScanPublisher::Impl {
  ScanPublisherConfig config;
  std::unique_ptr<transport::Relay> relay;
  std::unique_ptr<transport::Client> client;
  std::string viewer_url;
  std::string token;
  std::uint32_t sender_id = 0;

  // Scan thread only.
  std::map<MapBlockKey, std::uint64_t> queued_versions;
  Clock::time_point last_state{}, last_image{};
  bool first = true;
  float voxel_m = 0;
  std::uint32_t fused = 0, lost = 0;

  mutable std::mutex mu;  // guards everything below
  std::condition_variable wake;
  std::optional<Transform3d> T_room_world;  // set by the first Publish
  bool info_sent = false;
  std::map<MapBlockKey, PendingBlock> pending;
  std::optional<PendingState> pending_state;
  codec::ScanState last_state_sent;
  bool have_state = false;
  bool resend_state = false;
  bool snapshot_wanted =
      true;                // the first map message is a snapshot (of what the first frame made)
  bool busy = false;       // the worker holds taken work
  int slow = 1;            // map_period multiplier while viewers fall behind
  bool flush_now = false;  // Flush: send pending blocks without waiting for map_hz
  Clock::time_point last_map{};
  Clock::duration map_period{};
  bool stop = false;
  std::uint32_t viewers = 0;
  std::string error;
  ScanPublisherCounters counters;
  std::atomic<bool> paused{false};

  // Worker thread only: what viewers in step hold, per block (its version and encoded geometry).
  struct SentBlock {
    std::uint64_t version = 0;
    Bytes geometry;
  };
  std::map<MapBlockKey, SentBlock> sent;
  std::uint64_t map_sequence = 0, state_sequence = 0;
  std::uint64_t store_version = 0;
  codec::GeometryEncoder encoder;
  io::JpegEncoder jpeg;

  std::thread worker, receiver;

  void Run();
  void Receive();
  bool SendMessage(codec::MessageType type, std::uint32_t stream, std::uint64_t& sequence,
                   std::uint16_t flags, const Bytes& payload);
  void SendInfo(const Transform3d& T_room_world);
  void SendBlocks(std::vector<codec::MapBlockEntry>& entries, bool snapshot);
  Status EncodeBlock(const TriangleMesh& mesh, Bytes& out);
};

bool ScanPublisher::Impl::SendMessage(codec::MessageType type, std::uint32_t stream,
                                      std::uint64_t& sequence, std::uint16_t flags,
                                      const Bytes& payload) {
  codec::MessageHeader h{.type = type,
                         .flags = flags,
                         .stream_id = stream,
                         .sender_id = sender_id,
                         .sequence = sequence++,
                         .capture_time_ns = transport::NowNs()};
  auto bytes = std::make_shared<Bytes>();
  codec::AppendMessage(h, payload, *bytes);
  // Map updates must not be lost: wait (on this thread, never the scan's) while the connection's
  // queue is more than half full.
  const std::size_t room = 4u << 20;
  while (client->queued_bytes() + bytes->size() > room && client->queued_bytes() > 0) {
    {
      std::lock_guard lock(mu);
      if (stop || !error.empty()) return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const std::size_t n = bytes->size();
  if (!client->Send(std::move(bytes))) {
    std::lock_guard lock(mu);
    if (error.empty()) error = "the connection to the relay refused a message (closed or full)";
    return false;
  }
  std::lock_guard lock(mu);
  ++counters.messages;
  counters.bytes += n;
  return true;
}

void ScanPublisher::Impl::SendInfo(const Transform3d& T) {
  std::uint64_t seq = 0;
  codec::StreamInfo map;
  map.stream_id = kMapStream;
  map.kind = "map";
  map.geometry = std::string(codec::GeometryBackendName(config.geometry.backend));
  map.appearance = config.geometry.send_colors ? "vertex" : "none";
  map.voxel_m = voxel_m;
  map.T_room_rig = T;
  SendMessage(codec::MessageType::kStreamInfo, kMapStream, seq, 0, codec::ToPayload(map));
  codec::StreamInfo state;
  state.stream_id = kStateStream;
  state.kind = "scan";
  state.T_room_rig = T;
  seq = 0;
  SendMessage(codec::MessageType::kStreamInfo, kStateStream, seq, 0, codec::ToPayload(state));
}

Status ScanPublisher::Impl::EncodeBlock(const TriangleMesh& mesh, Bytes& out) {
  out.resize(
      codec::GeometryEncodeBound(mesh.num_vertices(), mesh.num_triangles(), config.geometry));
  TELEMESH_ASSIGN_OR_RETURN(const std::size_t n, encoder.Encode(mesh, config.geometry, out));
  out.resize(n);
  return {};
}

// Splits `entries` into messages of at most max_message_bytes (a block larger than that goes
// alone). A snapshot's first message has flags snapshot + keyframe, its others snapshot.
void ScanPublisher::Impl::SendBlocks(std::vector<codec::MapBlockEntry>& entries, bool snapshot) {
  codec::MapUpdateInfo info{voxel_m, static_cast<std::uint16_t>(fusion::kBlockSide), store_version};
  Bytes payload;
  std::size_t begin = 0;
  bool first_message = true;
  while (begin < entries.size() || (snapshot && first_message)) {
    std::size_t end = begin, size = codec::kMapUpdateHeaderSize;
    while (end < entries.size()) {
      const std::size_t add = codec::kMapBlockHeaderSize + entries[end].geometry.size();
      if (end > begin && size + add > config.max_message_bytes) break;
      size += add;
      ++end;
    }
    const auto part = std::span(entries).subspan(begin, end - begin);
    if (auto st = codec::WriteMapUpdate(info, part, payload); !st) {
      std::lock_guard lock(mu);
      error = st.error().message;
      return;
    }
    std::uint16_t flags = 0;
    if (snapshot) flags = codec::kFlagSnapshot | (first_message ? codec::kFlagKeyframe : 0);
    if (!SendMessage(codec::MessageType::kMapUpdate, kMapStream, map_sequence, flags, payload)) {
      return;
    }
    std::lock_guard lock(mu);
    for (const auto& e : part) {
      if (e.op == codec::BlockOp::kRemoved)
        ++counters.removed;
      else
        ++counters.block_meshes;
    }
    if (snapshot && first_message) ++counters.snapshots;
    first_message = false;
    begin = end;
  }
}

void ScanPublisher::Impl::Run() {
  Clock::time_point last_jpeg{};
  for (;;) {
    std::map<MapBlockKey, PendingBlock> blocks;
    std::optional<PendingState> state;
    std::optional<Transform3d> info_pose;
    bool snapshot = false, resend = false;
    {
      std::unique_lock lock(mu);
      // Block deltas go at most map_hz times a second: a block changed by several frames in
      // between is sent once, as it is now.
      const auto map_due = [&] {
        return !pending.empty() && (flush_now || Clock::now() - last_map >= map_period * slow);
      };
      wake.wait_for(lock, std::chrono::milliseconds(50), [&] {
        return stop || (T_room_world && (!info_sent || map_due() || pending_state ||
                                         snapshot_wanted || resend_state));
      });
      if (stop) return;
      if (!T_room_world) continue;  // nothing published yet
      if (!info_sent) {
        info_pose = T_room_world;
        info_sent = true;
      }
      if (map_due()) {
        blocks.swap(pending);
        last_map = Clock::now();
      }
      state.swap(pending_state);
      snapshot = snapshot_wanted;
      snapshot_wanted = false;
      resend = resend_state;
      resend_state = false;
      busy = true;
    }
    if (info_pose) SendInfo(*info_pose);
    // Deltas first, then (when asked) the snapshot, which then includes them.
    std::vector<codec::MapBlockEntry> entries;
    for (auto& [key, b] : blocks) {
      auto it = sent.find(key);
      if (!b.mesh) {
        if (it == sent.end()) continue;  // never sent: nothing to remove
        sent.erase(it);
        entries.push_back({key, codec::BlockOp::kRemoved, b.version, {}});
        continue;
      }
      const bool added = it == sent.end();
      SentBlock& s = sent[key];
      if (auto st = EncodeBlock(*b.mesh, s.geometry); !st) {
        std::lock_guard lock(mu);
        error = st.error().message;
        sent.erase(key);
        continue;
      }
      s.version = b.version;
      store_version = std::max(store_version, b.version);
      entries.push_back(
          {key, added ? codec::BlockOp::kAdded : codec::BlockOp::kChanged, b.version, s.geometry});
    }
    if (!entries.empty()) SendBlocks(entries, false);
    if (snapshot) {
      std::vector<codec::MapBlockEntry> all;
      all.reserve(sent.size());
      for (const auto& [key, s] : sent)
        all.push_back({key, codec::BlockOp::kAdded, s.version, s.geometry});
      SendBlocks(all, true);
    }
    if (state || resend) {
      codec::ScanState out;
      {
        std::lock_guard lock(mu);
        if (state) last_state_sent = state->state;
        out = last_state_sent;
        have_state = true;
      }
      out.paused = paused.load();
      out.jpeg.clear();
      bool with_image = false;
      if (state && state->image && state->image->width() > 0) {
        auto j = jpeg.Encode(state->image->view(), config.jpeg_quality);
        if (j) {
          out.jpeg.assign(j->begin(), j->end());
          with_image = true;
          last_jpeg = Clock::now();
        }
      }
      Bytes payload;
      if (auto st = codec::WriteScanState(out, payload); st) {
        if (SendMessage(codec::MessageType::kMapUpdate, kStateStream, state_sequence, 0, payload)) {
          std::lock_guard lock(mu);
          ++counters.states;
          if (with_image) ++counters.images;
        }
      }
    }
    {
      std::lock_guard lock(mu);
      busy = false;
    }
    wake.notify_all();
  }
}

void ScanPublisher::Impl::Receive() {
  for (;;) {
    {
      std::lock_guard lock(mu);
      if (stop) return;
    }
    auto m = client->Receive(std::chrono::milliseconds(100));
    if (!m) {
      std::lock_guard lock(mu);
      if (!stop && error.empty()) error = m.error().message;
      return;
    }
    if (!*m) continue;
    const transport::Message& msg = **m;
    if (msg.header.type == codec::MessageType::kControl) {
      auto c = codec::ParseControl(msg.payload());
      if (!c) continue;
      std::lock_guard lock(mu);
      if (c->action == "keyframe") {
        snapshot_wanted = true;
      } else if (c->action == "pause" || c->action == "resume") {
        const bool p = c->action == "pause";
        if (p) ++counters.pauses;
        if (paused.exchange(p) != p) resend_state = have_state;
      }
      wake.notify_all();
    } else if (msg.header.type == codec::MessageType::kStats) {
      auto s = codec::ParseStats(msg.payload());
      if (!s) continue;
      std::lock_guard lock(mu);
      viewers = s->viewers;
      // A viewer's queue at the relay is growing: send the deltas less often (each then carries
      // more blocks changed in between, but every block once), down to one update in 8 periods.
      if (s->queued > 8)
        slow = std::min(slow * 2, 8);
      else if (s->queued <= 2)
        slow = std::max(slow / 2, 1);
      // Nobody left to resume it: the scan goes on.
      if (viewers == 0 && paused.exchange(false)) resend_state = have_state;
    }
  }
}

Expected<std::unique_ptr<ScanPublisher>> ScanPublisher::Start(const ScanPublisherConfig& config) {
  if (config.camera.width <= 0 || config.camera.height <= 0 || !(config.camera.fx > 0) ||
      !(config.camera.fy > 0)) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("scan publisher: camera {}x{} fx {} fy {} is not a camera", config.camera.width,
                    config.camera.height, config.camera.fx, config.camera.fy));
  }
  if (!codec::IsValidRoomName(config.room)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("scan publisher: room '{}' is not 1-64 characters of A-Z a-z "
                                 "0-9 _ . -",
                                 config.room));
  }
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  std::string url = config.relay_url;
  if (url.empty()) {
    impl->token = config.token.empty() ? RandomToken() : config.token;
    transport::RelayConfig rc;
    rc.port = config.port;
    rc.room_tokens[config.room] = {impl->token, impl->token};
    rc.default_tokens = {RandomToken(), RandomToken()};  // no other room is open
    rc.web_root = config.web_root;
    TELEMESH_ASSIGN_OR_RETURN(impl->relay, transport::Relay::Start(rc));
    const std::uint16_t port = impl->relay->port();
    url = fmt::format("ws://127.0.0.1:{}/room/{}", port, config.room);
    impl->viewer_url = fmt::format("http://127.0.0.1:{}/?room={}&token={}&mode=scan", port,
                                   config.room, impl->token);
  } else {
    TELEMESH_ASSIGN_OR_RETURN(const auto parsed, transport::ParseRelayUrl(url));
    impl->token = config.token.empty() ? parsed.token : config.token;
    const auto q = url.find('?');
    impl->viewer_url = q == std::string::npos ? url : url.substr(0, q);
  }
  codec::Hello hello;
  hello.role = codec::Role::kPublisher;
  hello.token = impl->token;
  hello.name = "scan";
  TELEMESH_ASSIGN_OR_RETURN(impl->client,
                            transport::Client::Connect(url, hello, config.connect_timeout));
  impl->sender_id = impl->client->client_id();
  impl->map_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::max(0.1, config.map_hz)));
  Impl* p = impl.get();
  impl->worker = std::thread([p] { p->Run(); });
  impl->receiver = std::thread([p] { p->Receive(); });
  return std::unique_ptr<ScanPublisher>(new ScanPublisher(std::move(impl)));
}

ScanPublisher::ScanPublisher(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

ScanPublisher::~ScanPublisher() {
  {
    std::lock_guard lock(impl_->mu);
    impl_->stop = true;
  }
  impl_->wake.notify_all();
  if (impl_->worker.joinable()) impl_->worker.join();
  if (impl_->receiver.joinable()) impl_->receiver.join();
  impl_->client->Close("scan finished");
  if (impl_->relay) impl_->relay->Stop();
}

void ScanPublisher::Publish(const ScanPipeline& pipeline, const ScanFrameResult& result,
                            const RGBDFrame& frame) {
  Impl& m = *impl_;
  const auto& store = pipeline.meshes();
  m.voxel_m = pipeline.config().tsdf.voxel_m;
  if (result.fused)
    ++m.fused;
  else
    ++m.lost;
  // Copy the changed blocks' meshes now: the store changes under the worker otherwise.
  std::vector<std::pair<MapBlockKey, PendingBlock>> changed;
  for (const auto* list : {&result.delta.added, &result.delta.changed}) {
    for (const fusion::BlockIndex& b : *list) {
      const meshing::BlockMesh* mesh = store.Find(b);
      if (!mesh) continue;
      m.queued_versions[KeyOf(b)] = mesh->version;
      changed.push_back({KeyOf(b), PendingBlock{mesh->version, mesh->mesh}});
    }
  }
  for (const fusion::BlockIndex& b : result.delta.removed) {
    m.queued_versions.erase(KeyOf(b));
    changed.push_back({KeyOf(b), PendingBlock{store.version(), std::nullopt}});
  }
  // The scan state, at most state_hz times a second (and always for the first frame).
  std::optional<PendingState> state;
  const auto now = Clock::now();
  const auto period = std::chrono::duration<double>(1.0 / std::max(0.1, m.config.state_hz));
  if (m.first || now - m.last_state >= period) {
    m.last_state = now;
    PendingState s;
    codec::ScanState& st = s.state;
    const Eigen::Matrix4d T = result.T_world_cam.ToMatrix();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) st.T_world_cam[4 * r + c] = static_cast<float>(T(r, c));
    const auto& K = m.config.camera;
    st.fx = static_cast<float>(K.fx);
    st.fy = static_cast<float>(K.fy);
    st.cx = static_cast<float>(K.cx);
    st.cy = static_cast<float>(K.cy);
    st.width = static_cast<std::uint16_t>(K.width);
    st.height = static_cast<std::uint16_t>(K.height);
    const auto& traj = pipeline.trajectory();
    st.frame_index = traj.empty() ? 0 : traj.size() - 1;
    st.fused = result.fused;
    st.tracking = result.relocalised ? codec::TrackingState::kRelocalised
                  : result.fused     ? codec::TrackingState::kOk
                                     : codec::TrackingState::kLost;
    st.frames_fused = m.fused;
    st.frames_lost = m.lost;
    const std::size_t step = traj.size() / kMaxTrajectoryPoints + 1;
    for (std::size_t i = 0; i < traj.size(); i += step) {
      for (int k = 0; k < 3; ++k) st.trajectory.push_back(static_cast<float>(traj[i].t[k]));
    }
    if (!traj.empty() && (traj.size() - 1) % step != 0) {
      for (int k = 0; k < 3; ++k) st.trajectory.push_back(static_cast<float>(traj.back().t[k]));
    }
    const auto image_period = std::chrono::duration<double>(1.0 / std::max(0.1, m.config.image_hz));
    if (!frame.color.empty() && (m.first || now - m.last_image >= image_period)) {
      m.last_image = now;
      s.image.emplace();
      Decimate(frame.color, m.config.image_width, *s.image);
    }
    state = std::move(s);
  }
  {
    std::lock_guard lock(m.mu);
    if (!m.T_room_world) m.T_room_world = RoomFromFirstPose(result.T_world_cam);
    for (auto& [key, b] : changed) m.pending[key] = std::move(b);
    if (state) {
      // A newer picture replaces an older one the worker has not taken; a state without one keeps
      // it.
      if (!state->image && m.pending_state && m.pending_state->image) {
        state->image = std::move(m.pending_state->image);
      }
      m.pending_state = std::move(state);
    }
  }
  m.first = false;
  m.wake.notify_all();
}

bool ScanPublisher::Flush(const ScanPipeline& pipeline, std::chrono::milliseconds timeout) {
  Impl& m = *impl_;
  // Whatever changed without passing through Publish (FlushMesh after the last frame).
  const auto& store = pipeline.meshes();
  std::map<MapBlockKey, std::uint64_t> now;
  std::vector<std::pair<MapBlockKey, PendingBlock>> changed;
  for (const meshing::BlockMesh* b : store.Meshes()) {
    const MapBlockKey key = KeyOf(b->index);
    now[key] = b->version;
    auto it = m.queued_versions.find(key);
    if (it == m.queued_versions.end() || it->second != b->version) {
      changed.push_back({key, PendingBlock{b->version, b->mesh}});
    }
  }
  for (const auto& [key, version] : m.queued_versions) {
    if (!now.contains(key)) changed.push_back({key, PendingBlock{store.version(), std::nullopt}});
  }
  m.queued_versions = std::move(now);
  std::unique_lock lock(m.mu);
  for (auto& [key, b] : changed) m.pending[key] = std::move(b);
  m.flush_now = true;
  m.wake.notify_all();
  const bool drained = m.wake.wait_for(lock, timeout, [&] {
    return m.stop || !m.error.empty() ||
           (m.info_sent && m.pending.empty() && !m.pending_state && !m.busy);
  });
  lock.unlock();
  // Then until the connection has written it.
  const auto deadline = Clock::now() + timeout;
  while (drained && m.client->queued_bytes() > 0 && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return drained && m.client->queued_bytes() == 0 && connection_error().empty();
}

bool ScanPublisher::paused() const { return impl_->paused.load(); }
std::string ScanPublisher::viewer_url() const { return impl_->viewer_url; }
std::uint16_t ScanPublisher::port() const { return impl_->relay ? impl_->relay->port() : 0; }
ScanPublisherCounters ScanPublisher::counters() const {
  std::lock_guard lock(impl_->mu);
  return impl_->counters;
}
std::string ScanPublisher::connection_error() const {
  std::lock_guard lock(impl_->mu);
  return impl_->error;
}

}  // namespace telemesh::pipeline
