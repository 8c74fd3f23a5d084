// The scan's live view (docs/viewer.md, "Scan mode"): turns each ScanPipeline frame into map
// updates (block mesh deltas, codec/map_update.hpp) and the scan's state (pose, trajectory,
// tracking, a small picture), and publishes them into a relay room, its own on 127.0.0.1 or an
// external one. A viewer joining later gets a snapshot of the whole map first, then the deltas (the
// relay's map rule, docs/relay.md). Viewers may pause integration (Control "pause", "resume"); the
// scan loop asks paused().
//
// Publish() only copies what changed (the delta's block meshes, the pose, a decimated picture) into
// a pending set under a lock; a thread of the publisher encodes and sends it. Pending deltas of the
// same block merge (only the newest mesh is sent), so the scan loop never waits for the network.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "telemesh/codec/mesh_codec.hpp"
#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/pipeline/scan.hpp"

namespace telemesh::pipeline {

struct ScanPublisherConfig {
  // Empty: start a relay on 127.0.0.1:`port` (0 = a free port) serving `web_root`; else publish to
  // this relay room URL (ws://host:port/room/NAME, tcp://..., ?token=T).
  std::string relay_url;
  std::uint16_t port = 0;
  std::string room = "scan";
  std::string token;         // the room's token (own relay: empty = a random one)
  std::string web_root;      // own relay: the web viewer's folder (empty: none)
  PinholeIntrinsics camera;  // the depth camera (frustum in the viewer)
  // Block meshes: meshopt, quantized in each block's box (a 16 cm block at 12 bits: 40 µm steps).
  codec::GeometryConfig geometry{
      .position_bits = 12, .send_source_camera = false, .send_uvs = false};
  // Block deltas per second at most: the blocks changed in between are merged (each sent once, as
  // it is then), which bounds the bitrate a viewer has to keep up with.
  double map_hz = 2;
  double state_hz = 10;   // scan state messages per second at most
  double image_hz = 3;    // of them, with the current colour image
  int image_width = 320;  // the picture is decimated to at most this width
  int jpeg_quality = 70;
  std::size_t max_message_bytes = 2u << 20;  // larger updates are split
  std::chrono::milliseconds connect_timeout{10000};
};

// What the publisher has sent so far (thread-safe snapshot of counters).
struct ScanPublisherCounters {
  std::uint64_t messages = 0, bytes = 0;
  std::uint64_t block_meshes = 0;  // added or changed entries sent
  std::uint64_t removed = 0;
  std::uint64_t snapshots = 0;  // snapshots started (one per joining viewer)
  std::uint64_t states = 0, images = 0;
  std::uint64_t pauses = 0;  // Control "pause" received
};

class ScanPublisher {
 public:
  // Starts the relay (or connects to `relay_url`) and the publisher's threads. kIo when the port
  // cannot be bound or the relay not reached, kInvalidArgument for a bad URL or camera.
  static Expected<std::unique_ptr<ScanPublisher>> Start(const ScanPublisherConfig& config);
  ~ScanPublisher();  // stops the threads, closes the connection, stops an own relay
  ScanPublisher(const ScanPublisher&) = delete;
  ScanPublisher& operator=(const ScanPublisher&) = delete;

  // Once per processed frame, after pipeline.Process: the result's mesh delta, pose and tracking,
  // and the frame's colour image (may be empty). Cheap; never blocks on the network.
  void Publish(const ScanPipeline& pipeline, const ScanFrameResult& result, const RGBDFrame& frame);
  // After the last frame: queues what FlushMesh() or a last Publish left and waits up to
  // `timeout` until everything is encoded and handed to the connection; true when it was.
  bool Flush(const ScanPipeline& pipeline, std::chrono::milliseconds timeout);

  // True while a viewer has paused integration (it resumes by itself when no viewer is left).
  bool paused() const;
  // Own relay: the web viewer's page (http://127.0.0.1:PORT/?room=...&token=...&mode=scan); an
  // external relay: the room URL without its token.
  std::string viewer_url() const;
  std::uint16_t port() const;  // own relay's port (0 with an external relay)
  ScanPublisherCounters counters() const;
  // The error that ended the connection to the relay (empty while it is up).
  std::string connection_error() const;

  struct Impl;

 private:
  explicit ScanPublisher(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::pipeline
