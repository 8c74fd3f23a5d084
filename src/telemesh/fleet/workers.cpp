// The fleet's robot client and workers (docs/fleet.md, "Pipeline").
#include "telemesh/fleet/workers.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <set>
#include <string_view>
#include <thread>
#include <utility>

#include <fmt/format.h>

#include "telemesh/codec/map_node.hpp"
#include "telemesh/core/little_endian.hpp"
#include "telemesh/fleet/georef.hpp"

namespace telemesh::fleet {

namespace {

constexpr std::uint32_t kSegmentedMagic = 0x4753'4D54;  // "TMSG"
constexpr std::uint32_t kEndMagic = 0x4E45'4D54;        // "TMEN"
constexpr std::uint8_t kSegmentedVersion = 1;
constexpr std::uint32_t kEndUpdateBit = 0x8000'0000u;
constexpr std::size_t kSegmentedHeader = 28;  // magic, version+pad, robot, seq, uplink size, points

using WorkClock = std::chrono::steady_clock;

double MsSince(WorkClock::time_point t0) {
  return std::chrono::duration<double, std::milli>(WorkClock::now() - t0).count();
}

std::string NextSeqKey(std::uint32_t robot) { return fmt::format("robot:{}:next_seq", robot); }

double Yaw(const Transform3d& T) {
  const Eigen::Vector3d x = T.R.col(0);
  return std::atan2(x.y(), x.x());
}

void RobotStatePayload(std::uint32_t robot, double t_s, const Transform3d& T,
                       std::vector<std::uint8_t>& out) {
  const codec::FleetRobotState s{robot, t_s, T.t.x(), T.t.y(), T.t.z(), Yaw(T)};
  (void)codec::WriteFleetRobots(std::span<const codec::FleetRobotState>(&s, 1), out);
}

}  // namespace

std::string IngestStream(std::uint32_t robot) { return fmt::format("fleet:ingest:{}", robot); }
std::string SegmentedStream(std::uint32_t robot) {
  return fmt::format("fleet:segmented:{}", robot);
}

void WriteSegmented(std::span<const std::uint8_t> uplink, std::uint32_t robot, std::uint64_t seq,
                    std::span<const std::uint8_t> ground, std::vector<std::uint8_t>& out) {
  const std::size_t packed = (ground.size() + 7) / 8;
  out.assign(kSegmentedHeader + uplink.size() + packed, 0);
  std::uint8_t* p = out.data();
  Store32(p, kSegmentedMagic);
  p[4] = kSegmentedVersion;
  Store32(p + 8, robot);
  Store64(p + 12, seq);
  Store32(p + 20, static_cast<std::uint32_t>(uplink.size()));
  Store32(p + 24, static_cast<std::uint32_t>(ground.size()));
  if (!uplink.empty()) std::memcpy(p + kSegmentedHeader, uplink.data(), uplink.size());
  std::uint8_t* bits = p + kSegmentedHeader + uplink.size();
  for (std::size_t i = 0; i < ground.size(); ++i)
    if (ground[i] == kGroundLabel)
      bits[i >> 3] = static_cast<std::uint8_t>(bits[i >> 3] | (1u << (i & 7)));
}

void WriteEndOfStream(std::uint32_t robot, std::uint64_t seq, std::vector<std::uint8_t>& out) {
  out.assign(kSegmentedHeader, 0);
  Store32(out.data(), kEndMagic);
  out[4] = kSegmentedVersion;
  Store32(out.data() + 8, robot);
  Store64(out.data() + 12, seq);
}

Expected<SegmentedView> ParseSegmented(std::span<const std::uint8_t> bytes) {
  const auto bad = [](const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, "segmented scan: " + what);
  };
  if (bytes.size() < kSegmentedHeader)
    return bad(
        fmt::format("{} bytes, shorter than the {}-byte header", bytes.size(), kSegmentedHeader));
  const std::uint8_t* p = bytes.data();
  const std::uint32_t magic = Load32(p);
  if (magic != kSegmentedMagic && magic != kEndMagic)
    return bad(fmt::format("magic 0x{:08x} is neither TMSG nor TMEN", magic));
  if (p[4] != kSegmentedVersion)
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("segmented scan: version {} (this build reads {})", p[4], kSegmentedVersion));
  SegmentedView v;
  v.end_of_stream = magic == kEndMagic;
  v.robot = Load32(p + 8);
  v.seq = Load64(p + 12);
  const std::uint64_t uplink = Load32(p + 20), points = Load32(p + 24);
  if (v.end_of_stream) {
    if (bytes.size() != kSegmentedHeader || uplink != 0 || points != 0)
      return bad(fmt::format("end of stream with {} bytes", bytes.size()));
    return v;
  }
  const std::uint64_t need = kSegmentedHeader + uplink + (points + 7) / 8;
  if (need != bytes.size())
    return bad(fmt::format("uplink_size {} and points {} need {} bytes, the message has {}", uplink,
                           points, need, bytes.size()));
  v.uplink = bytes.subspan(kSegmentedHeader, static_cast<std::size_t>(uplink));
  const std::uint8_t* bits = p + kSegmentedHeader + uplink;
  v.ground.resize(static_cast<std::size_t>(points));
  for (std::size_t i = 0; i < v.ground.size(); ++i)
    v.ground[i] = ((bits[i >> 3] >> (i & 7)) & 1u) != 0 ? kGroundLabel : kNonGroundLabel;
  return v;
}

std::uint64_t ViewVersion(std::span<const std::uint8_t> view) {
  if (view.size() < codec::kMapNodeHeaderSize || Load32(view.data()) != codec::kMapNodeMagic)
    return 0;
  return Load64(view.data() + 24);
}

// ---------------------------------------------------------------------------------------------
// Robot client

Expected<std::unique_ptr<RobotClient>> RobotClient::Create(RobotSource& source, Broker& broker,
                                                           storage::MapStore& store,
                                                           const RobotClientConfig& config) {
  std::unique_ptr<RobotClient> c(new RobotClient());
  c->source_ = &source;
  c->broker_ = &broker;
  c->store_ = &store;
  c->config_ = config;
  c->robot_ = source.robot();
  TELEMESH_ASSIGN_OR_RETURN(const auto next, store.GetMeta(NextSeqKey(c->robot_)));
  if (next) {
    char* end = nullptr;
    c->next_seq_ = std::strtoull(next->c_str(), &end, 10);
  }
  return c;
}

Expected<bool> RobotClient::Step() {
  TELEMESH_ASSIGN_OR_RETURN(const bool more, source_->Next(frame_));
  std::vector<std::uint8_t> bytes;
  if (!more) {
    WriteEndOfStream(robot_, next_seq_, bytes);
    TELEMESH_RETURN_IF_ERROR(broker_->Publish(IngestStream(robot_), bytes, config_.maxlen));
    return false;
  }
  const auto t0 = WorkClock::now();
  frame_.robot = robot_;
  frame_.seq = next_seq_;
  // Per-point classes are the simulator's ground truth, which a robot does not have.
  frame_.scan.cloud.labels.clear();
  if (!config_.send_intensity) frame_.scan.intensity.clear();
  // Images at the texture's rate: a frame carries them when 1 / image_hz has passed.
  if (config_.image_hz <= 0) {
    frame_.images.clear();
  } else if (!frame_.images.empty()) {
    if (frame_.t_s - last_image_t_ + 1e-6 < 1.0 / config_.image_hz) {
      frame_.images.clear();
    } else {
      last_image_t_ = frame_.t_s;
    }
  }
  TELEMESH_ASSIGN_OR_RETURN(const auto uplink, EncodeUplink(frame_, config_.uplink));
  stats_.encode_ms += MsSince(t0);
  TELEMESH_RETURN_IF_ERROR(broker_->Publish(IngestStream(robot_), uplink, config_.maxlen));
  ++next_seq_;
  TELEMESH_RETURN_IF_ERROR(store_->PutMeta(NextSeqKey(robot_), std::to_string(next_seq_)));
  RobotStatePayload(robot_, frame_.t_s, frame_.T_world_base, bytes);
  TELEMESH_RETURN_IF_ERROR(store_->PutRobot(robot_, bytes));
  if (stats_.frames == 0) stats_.first_t_s = frame_.t_s;
  stats_.last_t_s = frame_.t_s;
  ++stats_.frames;
  stats_.images += frame_.images.size();
  stats_.bytes += uplink.size();
  return true;
}

// ---------------------------------------------------------------------------------------------
// Workers

struct Worker::Impl {
  WorkerConfig config;
  Broker* broker = nullptr;
  storage::MapStore* store = nullptr;
  WorkerStats stats;
  std::vector<std::uint32_t> robots;
  std::vector<std::string> streams;
  WorkClock::time_point last_robots{}, last_claim{};
  // Segmentation
  GroundSegmenter segmenter;
  std::vector<Eigen::Vector3f> world, relative;
  std::vector<std::uint8_t> labels, out;
  // Reconstruction
  TerrainBuilder builder;
  SendingPolicy policy;
  struct Cached {
    std::uint64_t version = 0;
    std::vector<std::uint8_t> view;
  };
  std::map<NodeKey, Cached> cache;
  std::vector<NodeKey> touched, dirty, unsent;
  std::vector<std::uint8_t> ground;
  std::vector<std::uint8_t> state, view;

  Impl(const WorkerConfig& c, Broker& b, storage::MapStore& s)
      : config(c),
        broker(&b),
        store(&s),
        segmenter(c.ground),
        builder(c.terrain),
        policy(PolicyFor(c)) {}

  static SendingPolicyConfig PolicyFor(const WorkerConfig& c) {
    SendingPolicyConfig p = c.policy;
    p.node_size_m = c.terrain.node_size_m;
    if (c.max_range_m > 0 && p.left_behind_m <= 0)
      p.left_behind_m = c.max_range_m + 0.75 * c.terrain.node_size_m;
    return p;
  }

  const char* Group() const {
    return config.role == WorkerRole::kSegment ? kSegmentGroup : kReconstructGroup;
  }
  std::string StreamOf(std::uint32_t robot) const {
    return config.role == WorkerRole::kSegment ? IngestStream(robot) : SegmentedStream(robot);
  }

  Status RefreshRobots(bool force) {
    if (!force &&
        WorkClock::now() - last_robots < std::chrono::milliseconds(config.robots_every_ms))
      return {};
    last_robots = WorkClock::now();
    TELEMESH_ASSIGN_OR_RETURN(const auto list, store->Robots());
    for (const storage::RobotRecord& r : list) {
      if (std::find(robots.begin(), robots.end(), r.robot) != robots.end()) continue;
      TELEMESH_RETURN_IF_ERROR(broker->EnsureGroup(StreamOf(r.robot), Group()));
      robots.push_back(r.robot);
      streams.push_back(StreamOf(r.robot));
    }
    return {};
  }

  Status Handle(const StreamEntry& e) {
    if (e.deliveries > config.max_deliveries) {
      ++stats.dead_letters;
      return broker->DeadLetter(Group(), e,
                                fmt::format("delivered {} times without being processed (limit {})",
                                            e.deliveries, config.max_deliveries));
    }
    Status processed = config.role == WorkerRole::kSegment ? Segment(e) : Reconstruct(e);
    if (!processed) {
      const Error& err = processed.error();
      // The message itself is bad: it will never process. Anything else (the store, the broker)
      // is left pending and retried after the claim time.
      if (err.code == ErrorCode::kCorrupt || err.code == ErrorCode::kUnsupported ||
          err.code == ErrorCode::kOutOfRange || err.code == ErrorCode::kInvalidArgument) {
        ++stats.dead_letters;
        return broker->DeadLetter(Group(), e, err.ToString());
      }
      return processed;
    }
    return broker->Ack(e.stream, Group(), e.id);
  }

  Status Segment(const StreamEntry& e) {
    const auto t0 = WorkClock::now();
    if (e.payload.size() >= 4 && Load32(e.payload.data()) == kEndMagic) {
      TELEMESH_ASSIGN_OR_RETURN(const SegmentedView end, ParseSegmented(e.payload));
      WriteEndOfStream(end.robot, end.seq, out);
      ++stats.ends;
      TELEMESH_RETURN_IF_ERROR(
          broker->Publish(SegmentedStream(end.robot), out, config.segmented_maxlen));
      return {};
    }
    TELEMESH_ASSIGN_OR_RETURN(const RobotFrame frame, DecodeUplink(e.payload));
    FrameToWorld(frame, config.revolution_s, world);
    relative.resize(world.size());
    const Eigen::Vector3f origin = frame.T_world_base.t.cast<float>();
    for (std::size_t i = 0; i < world.size(); ++i) relative[i] = world[i] - origin;
    segmenter.Segment(relative, labels, frame.scan.azimuth_deg);
    WriteSegmented(e.payload, frame.robot, frame.seq, labels, out);
    stats.process_ms += MsSince(t0);
    ++stats.scans;
    TELEMESH_RETURN_IF_ERROR(
        broker->Publish(SegmentedStream(frame.robot), out, config.segmented_maxlen));
    return {};
  }

  // Loads the store's state of `key` into the builder (or drops the builder's when the store has
  // none), with its version and view.
  Status Reload(NodeKey key) {
    TELEMESH_ASSIGN_OR_RETURN(storage::NodeRecord r, store->Get(key.ix, key.iy));
    Cached& c = cache[key];
    c.version = r.version;
    c.view = std::move(r.view);
    if (r.version == 0 || r.state.empty()) {
      builder.DropNode(key);
      return {};
    }
    return builder.LoadState(r.state);
  }

  Status SyncTouched(std::span<const Eigen::Vector3f> points) {
    const double s = config.terrain.node_size_m;
    touched.clear();
    NodeKey last{INT32_MIN, INT32_MIN};
    for (const Eigen::Vector3f& p : points) {
      const NodeKey k = NodeKeyAt(p.x(), p.y(), s);
      if (k == last) continue;
      last = k;
      touched.push_back(k);
    }
    std::sort(touched.begin(), touched.end());
    touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
    if (touched.empty()) return {};
    std::int32_t x0 = INT32_MAX, y0 = INT32_MAX, x1 = INT32_MIN, y1 = INT32_MIN;
    for (const NodeKey& k : touched) {
      x0 = std::min(x0, k.ix), y0 = std::min(y0, k.iy);
      x1 = std::max(x1, k.ix), y1 = std::max(y1, k.iy);
    }
    TELEMESH_ASSIGN_OR_RETURN(const auto versions, store->List(x0, y0, x1, y1));
    std::map<NodeKey, std::uint64_t> now;
    for (const storage::NodeVersion& v : versions) now[{v.ix, v.iy}] = v.version;
    for (const NodeKey& k : touched) {
      const auto it = now.find(k);
      const std::uint64_t v = it == now.end() ? 0 : it->second;
      const auto c = cache.find(k);
      const std::uint64_t mine = c == cache.end() ? 0 : c->second.version;
      if (v != mine) TELEMESH_RETURN_IF_ERROR(Reload(k));
    }
    return {};
  }

  // Stores node `key` as the builder has it, for update `id`; its view refreshed when `send`.
  Expected<storage::ApplyResult> Store(NodeKey key, const std::string& id, bool send) {
    Cached& c = cache[key];
    TELEMESH_RETURN_IF_ERROR(builder.SaveState(key, state));
    const bool first = c.view.empty();
    if (send || first || config.send_every_update) {
      TELEMESH_RETURN_IF_ERROR(builder.WriteView(key, c.version + 1, view));
    } else {
      view = c.view;
    }
    TELEMESH_ASSIGN_OR_RETURN(const auto r,
                              store->Apply(key.ix, key.iy, id, c.version, state, view));
    switch (r) {
      case storage::ApplyResult::kApplied:
        ++c.version;
        ++stats.nodes_applied;
        if (send || first || config.send_every_update) {
          ++stats.views;
          stats.view_bytes += view.size();
          c.view = view;
        }
        break;
      case storage::ApplyResult::kAlreadyApplied:
        ++stats.already_applied;
        TELEMESH_RETURN_IF_ERROR(Reload(key));  // the builder merged it a second time
        break;
      case storage::ApplyResult::kVersionConflict:
        ++stats.conflicts;
        TELEMESH_RETURN_IF_ERROR(Reload(key));
        break;
    }
    return r;
  }

  Status Reconstruct(const StreamEntry& e) {
    const auto t0 = WorkClock::now();
    double store_ms = 0;
    TELEMESH_ASSIGN_OR_RETURN(const SegmentedView seg, ParseSegmented(e.payload));
    const std::string id = ScanName({seg.robot, seg.seq});
    if (seg.end_of_stream) {
      // The views refreshed at an end are updates of their own, named apart from the robot's scans
      // (the robot's id with the top bit set, the end's sequence): a robot that reconnects goes
      // on with the scan this end's seq names.
      const std::string end_id = ScanName({seg.robot | kEndUpdateBit, seg.seq});
      ++stats.ends;
      // Other workers may still hold this robot's last scans: wait (bounded) until this end is
      // the stream's only entry left in the group, so the views below include them.
      const auto wait_start = WorkClock::now();
      while (WorkClock::now() - wait_start < std::chrono::seconds(30)) {
        TELEMESH_ASSIGN_OR_RETURN(const StreamLag lag, broker->Lag(e.stream, Group()));
        if (lag.undelivered == 0 && lag.pending <= 1) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      return FlushViews(end_id);
    }
    TELEMESH_ASSIGN_OR_RETURN(const RobotFrame frame, DecodeUplink(seg.uplink));
    if (frame.scan.cloud.positions.size() != seg.ground.size())
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("segmented scan {}: {} ground flags for {} points", id,
                                   seg.ground.size(), frame.scan.cloud.positions.size()));
    FrameToWorld(frame, config.revolution_s, world);
    ground.assign(seg.ground.begin(), seg.ground.end());
    if (config.max_range_m > 0) {
      const Eigen::Vector2f c = frame.T_world_base.t.head<2>().cast<float>();
      const auto r2 = static_cast<float>(config.max_range_m * config.max_range_m);
      std::size_t n = 0;
      for (std::size_t i = 0; i < world.size(); ++i) {
        if ((world[i].head<2>() - c).squaredNorm() > r2) continue;
        world[n] = world[i];
        ground[n++] = ground[i];
      }
      world.resize(n);
      ground.resize(n);
    }
    std::vector<TerrainCamera> cameras;
    cameras.reserve(frame.images.size());
    for (const RobotImage& im : frame.images)
      cameras.push_back({&im.model, frame.T_world_base * im.T_base_cam, im.image.view()});
    const TerrainScan scan{world, ground, cameras};
    const PlanarPose pose{frame.T_world_base.t.head<2>(), Yaw(frame.T_world_base)};
    const std::uint32_t max_triangles =
        static_cast<std::uint32_t>(2 * builder.cells_per_side() * builder.cells_per_side());
    // Nodes the policy held back that the robot has now left behind: their views go out with this
    // scan.
    policy.TakeUnsent(seg.robot, pose, false, unsent);
    std::sort(unsent.begin(), unsent.end());
    // A conflict with another worker on one node: reload what changed and merge again. The nodes
    // already stored report kAlreadyApplied on the next pass and are reloaded.
    for (int attempt = 0; attempt < 5; ++attempt) {
      auto ts = WorkClock::now();
      TELEMESH_RETURN_IF_ERROR(SyncTouched(world));
      store_ms += MsSince(ts);
      std::map<NodeKey, std::uint32_t> points_before;
      for (const NodeKey& k : touched)
        points_before[k] = builder.HasNode(k) ? builder.Stats(k).points : 0;
      TELEMESH_RETURN_IF_ERROR(builder.AddScan(scan, dirty));
      bool conflict = false;
      for (const NodeKey& k : dirty) {
        const TerrainNodeStats st = builder.Stats(k);
        const GroundNodeUpdate up{
            k, st.triangles, max_triangles,
            EstimatedTriangles(k, config.terrain.node_size_m, pose.position, 50.0, max_triangles)};
        bool send = st.triangles > 0 && policy.SendGround(seg.robot, pose, up);
        const auto before = points_before.find(k);
        const std::uint32_t added =
            st.points - std::min(st.points, before == points_before.end() ? 0u : before->second);
        if (added > 0 && policy.SendPoints(seg.robot, k, added)) send = true;
        if (std::binary_search(unsent.begin(), unsent.end(), k)) send = true;
        ts = WorkClock::now();
        TELEMESH_ASSIGN_OR_RETURN(const auto r, Store(k, id, send));
        store_ms += MsSince(ts);
        if (r == storage::ApplyResult::kVersionConflict) conflict = true;
      }
      if (!conflict) break;
    }
    // Nodes the policy held back that the robot has now left behind get their final view (those
    // this scan changed got it above).
    for (const NodeKey& k : unsent) {
      if (!builder.HasNode(k) || std::binary_search(dirty.begin(), dirty.end(), k)) continue;
      const auto ts = WorkClock::now();
      TELEMESH_ASSIGN_OR_RETURN(const auto r, Store(k, id, true));
      (void)r;
      store_ms += MsSince(ts);
    }
    stats.process_ms += MsSince(t0);
    stats.store_ms += store_ms;
    ++stats.scans;
    return {};
  }

  // A robot's end of stream: every node whose view is older than its state gets its view now,
  // whichever worker merged what (the policy's state is per worker).
  Status FlushViews(const std::string& id) {
    TELEMESH_ASSIGN_OR_RETURN(const auto all,
                              store->List(INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX));
    for (const storage::NodeVersion& v : all) {
      const NodeKey k{v.ix, v.iy};
      TELEMESH_ASSIGN_OR_RETURN(storage::NodeRecord r, store->Get(v.ix, v.iy));
      if (r.state.empty() || ViewVersion(r.view) >= r.version) continue;
      for (int attempt = 0; attempt < 5; ++attempt) {
        TELEMESH_RETURN_IF_ERROR(Reload(k));
        if (!builder.HasNode(k)) break;
        Cached& c = cache[k];
        if (ViewVersion(c.view) >= c.version) break;
        TELEMESH_RETURN_IF_ERROR(builder.SaveState(k, state));
        TELEMESH_RETURN_IF_ERROR(builder.WriteView(k, c.version + 1, view));
        TELEMESH_ASSIGN_OR_RETURN(const auto res,
                                  store->Apply(k.ix, k.iy, id, c.version, state, view));
        if (res == storage::ApplyResult::kApplied) {
          ++c.version;
          c.view = view;
          ++stats.views;
          stats.view_bytes += view.size();
          break;
        }
        if (res == storage::ApplyResult::kAlreadyApplied) break;
      }
    }
    return {};
  }

  Expected<std::size_t> Poll() {
    TELEMESH_RETURN_IF_ERROR(RefreshRobots(false));
    if (streams.empty()) {
      // Nothing to read yet: wait as a blocking read would.
      std::this_thread::sleep_for(std::chrono::milliseconds(config.block_ms));
      return std::size_t{0};
    }
    std::size_t handled = 0;
    if (WorkClock::now() - last_claim >= std::chrono::milliseconds(config.claim_every_ms)) {
      last_claim = WorkClock::now();
      for (const std::string& s : streams) {
        TELEMESH_ASSIGN_OR_RETURN(
            auto claimed, broker->Claim(s, Group(), config.consumer, config.claim_idle_ms, 16));
        for (const StreamEntry& e : claimed) {
          ++stats.claimed;
          TELEMESH_RETURN_IF_ERROR(Handle(e));
          ++handled;
        }
      }
    }
    TELEMESH_ASSIGN_OR_RETURN(auto entries,
                              broker->Read(Group(), config.consumer, streams, 1, config.block_ms));
    for (const StreamEntry& e : entries) {
      TELEMESH_RETURN_IF_ERROR(Handle(e));
      ++handled;
    }
    return handled;
  }
};

Worker::Worker(const WorkerConfig& config, Broker& broker, storage::MapStore& store)
    : impl_(std::make_unique<Impl>(config, broker, store)) {}
Worker::~Worker() = default;

Expected<std::size_t> Worker::Poll() { return impl_->Poll(); }
const WorkerStats& Worker::stats() const { return impl_->stats; }

Expected<std::uint64_t> Worker::Lag() {
  TELEMESH_RETURN_IF_ERROR(impl_->RefreshRobots(true));
  std::uint64_t lag = 0;
  for (const std::string& s : impl_->streams) {
    TELEMESH_ASSIGN_OR_RETURN(const StreamLag l, impl_->broker->Lag(s, impl_->Group()));
    lag += l.total();
  }
  return lag;
}

}  // namespace telemesh::fleet
