// The scan's live view (pipeline/scan_publisher.hpp) over a real relay on 127.0.0.1: a viewer
// there from the start and one joining halfway both end with the scan's block mesh store exactly
// (keys, versions, triangle counts), each from one snapshot of its own plus deltas; the scan state
// carries the trajectory and pictures; Control "pause" pauses until "resume", or until no viewer
// is left.
#include "telemesh/pipeline/scan_publisher.hpp"

#include <map>
#include <thread>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "telemesh/codec/map_update.hpp"
#include "telemesh/sim/room_scan.hpp"
#include "telemesh/transport/client.hpp"

namespace telemesh::pipeline {
namespace {

using namespace std::chrono_literals;

// What a viewer makes of the map messages it receives.
struct ViewerMap {
  struct Block {
    std::uint64_t version = 0;
    std::size_t triangles = 0;
  };
  std::map<codec::MapBlockKey, Block> blocks;
  int snapshot_starts = 0;
  int map_messages = 0;
  int infos_map = 0, infos_scan = 0;
  std::uint32_t map_stream = 0, scan_stream = 0;
  codec::ScanState last_state;
  int states = 0, images = 0;
  std::string error;
  codec::MapUpdateDecoder decoder;
  codec::DecodedMapUpdate update;

  void Apply(const transport::Message& m) {
    const auto& h = m.header;
    if (h.type == codec::MessageType::kStreamInfo) {
      auto info = codec::ParseStreamInfo(m.payload());
      ASSERT_TRUE(info) << info.error().message;
      if (info->kind == "map") ++infos_map, map_stream = info->stream_id;
      if (info->kind == "scan") ++infos_scan, scan_stream = info->stream_id;
      return;
    }
    if (h.type != codec::MessageType::kMapUpdate) return;
    if (codec::MapPayloadMagic(m.payload()) == codec::kScanStateMagic) {
      auto st = codec::ParseScanState(m.payload(), last_state);
      ASSERT_TRUE(st) << st.error().message;
      ++states;
      if (!last_state.jpeg.empty()) ++images;
      return;
    }
    auto st = decoder.Decode(m.payload(), update);
    ASSERT_TRUE(st) << st.error().message;
    ++map_messages;
    if ((h.flags & codec::kFlagSnapshot) && (h.flags & codec::kFlagKeyframe)) {
      blocks.clear();
      ++snapshot_starts;
    }
    for (const auto& b : update.blocks) {
      if (b.op == codec::BlockOp::kRemoved) {
        blocks.erase(b.key);
      } else {
        blocks[b.key] = {b.version, b.mesh.num_triangles()};
      }
    }
  }

  // Receives until the relay has sent nothing but stats for `quiet`.
  void Drain(transport::Client& c, std::chrono::milliseconds quiet) {
    auto last = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - last < quiet) {
      auto m = c.Receive(50ms);
      ASSERT_TRUE(m) << m.error().message;
      if (!*m || (*m)->header.type == codec::MessageType::kStats) continue;
      Apply(**m);
      last = std::chrono::steady_clock::now();
    }
  }
};

std::unique_ptr<transport::Client> Viewer(std::uint16_t port, const std::string& token) {
  codec::Hello hello;
  hello.role = codec::Role::kViewer;
  hello.token = token;
  hello.name = "test viewer";
  auto c = transport::Client::Connect(fmt::format("ws://127.0.0.1:{}/room/scan", port), hello, 10s);
  EXPECT_TRUE(c) << c.error().message;
  return c ? std::move(*c) : nullptr;
}

void SendControl(transport::Client& c, const std::string& action) {
  codec::MessageHeader h{.type = codec::MessageType::kControl, .sender_id = c.client_id()};
  c.Send(std::make_shared<std::vector<std::uint8_t>>(
      codec::MakeJsonMessage(codec::MessageType::kControl, codec::Control{action, 0, 0}, h)));
}

template <typename F>
bool WaitUntil(F done, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(10ms);
  }
  return true;
}

TEST(ScanPublisher, ViewersOldAndLateEndWithTheStoreAndPauseReachesTheScan) {
  const Parallel pool(2);
  sim::RoomScanConfig rc;
  rc.noise = false;
  rc.distortion = false;
  auto room = sim::RoomScan::Create(rc, pool);
  ASSERT_TRUE(room) << room.error().message;
  const PinholeIntrinsics K = (*room)->profile().depth_camera.intrinsics;
  ScanConfig config;
  config.track = false;  // the simulator's poses
  config.tsdf.voxel_m = 0.04f;
  config.tsdf.truncation_m = 0.16f;
  ScanPipeline scan(config, K, pool);

  ScanPublisherConfig pc;
  pc.camera = K;
  pc.token = "scan-token";
  pc.image_hz = 100;  // every state with a picture
  auto publisher = ScanPublisher::Start(pc);
  ASSERT_TRUE(publisher) << publisher.error().message;
  ScanPublisher& pub = **publisher;
  EXPECT_NE(pub.port(), 0);
  EXPECT_EQ(pub.viewer_url(),
            fmt::format("http://127.0.0.1:{}/?room=scan&token=scan-token&mode=scan", pub.port()));

  auto early = Viewer(pub.port(), pc.token);
  ASSERT_TRUE(early);
  ViewerMap a, b;
  std::unique_ptr<transport::Client> late;
  constexpr int kFrames = 12;
  RGBDFrame frame;
  for (int i = 0; i < kFrames; ++i) {
    Transform3d T;
    ASSERT_TRUE((*room)->Render(i * 10, pool, frame, T));
    auto r = scan.Process(frame.depth, frame.color, T);
    ASSERT_TRUE(r) << r.error().message;
    pub.Publish(scan, *r, frame);
    std::this_thread::sleep_for(120ms);  // a state (10 Hz) per frame
    if (i == kFrames / 2) {
      late = Viewer(pub.port(), pc.token);
      ASSERT_TRUE(late);
    }
  }
  scan.FlushMesh();
  ASSERT_TRUE(pub.Flush(scan, 10s)) << pub.connection_error();
  a.Drain(*early, 1500ms);
  b.Drain(*late, 500ms);

  // Both hold the store.
  const auto& store = scan.meshes();
  ASSERT_GT(store.size(), 20u);
  for (ViewerMap* v : {&a, &b}) {
    SCOPED_TRACE(v == &a ? "early viewer" : "late viewer");
    EXPECT_EQ(v->infos_map, 1);
    EXPECT_EQ(v->infos_scan, 1);
    EXPECT_EQ(v->snapshot_starts, 1);  // its own, not the other's
    EXPECT_EQ(v->blocks.size(), store.size());
    std::size_t same = 0;
    for (const meshing::BlockMesh* m : store.Meshes()) {
      auto it = v->blocks.find({m->index.x, m->index.y, m->index.z});
      if (it != v->blocks.end() && it->second.version == m->version &&
          it->second.triangles == m->mesh.num_triangles()) {
        ++same;
      }
    }
    EXPECT_EQ(same, store.size());
    EXPECT_GT(v->states, 0);
    EXPECT_GT(v->images, 0);
    EXPECT_EQ(v->last_state.frame_index, static_cast<std::uint64_t>(kFrames - 1));
    EXPECT_EQ(v->last_state.trajectory.size(), 3u * kFrames);
    EXPECT_EQ(v->last_state.width, K.width);
    EXPECT_FALSE(v->last_state.paused);
  }
  // The early viewer saw the first half as deltas; the late one had it in its snapshot.
  EXPECT_GT(a.map_messages, b.map_messages);
  EXPECT_EQ(pub.counters().snapshots, 2u);

  // Pause and resume from a viewer; the state says so.
  SendControl(*late, "pause");
  EXPECT_TRUE(WaitUntil([&] { return pub.paused(); }, 3s));
  a.Drain(*early, 500ms);
  EXPECT_TRUE(a.last_state.paused);
  SendControl(*late, "resume");
  EXPECT_TRUE(WaitUntil([&] { return !pub.paused(); }, 3s));
  a.Drain(*early, 500ms);
  EXPECT_FALSE(a.last_state.paused);
  // Paused, then every viewer leaves: the scan goes on by itself.
  SendControl(*early, "pause");
  EXPECT_TRUE(WaitUntil([&] { return pub.paused(); }, 3s));
  early->Close();
  late->Close();
  EXPECT_TRUE(WaitUntil([&] { return !pub.paused(); }, 5s));
  EXPECT_EQ(pub.connection_error(), "");
}

TEST(ScanPublisher, StartRefusesABadCameraAndRoom) {
  ScanPublisherConfig pc;
  auto bad = ScanPublisher::Start(pc);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message, "scan publisher: camera 0x0 fx 0 fy 0 is not a camera");
  pc.camera = {64, 48, 50, 50, 31.5, 23.5};
  pc.room = "../x";
  bad = ScanPublisher::Start(pc);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message,
            "scan publisher: room '../x' is not 1-64 characters of A-Z a-z 0-9 _ . -");
}

}  // namespace
}  // namespace telemesh::pipeline
