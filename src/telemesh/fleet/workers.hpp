// The fleet's roles over a Broker and a MapStore (docs/fleet.md, "Pipeline"): the robot client
// publishes its frames to its ingest stream; segmentation workers label the ground and pass each
// scan on; reconstruction workers merge it into the map nodes it touches, idempotently by scan id,
// and refresh a node's viewer payload when seed 003's sending policy says so. The one-machine run
// and the cluster use these same classes (MemoryBroker + a SQLite store, or Redis for both).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/fleet/broker.hpp"
#include "telemesh/fleet/ground.hpp"
#include "telemesh/fleet/robot_source.hpp"
#include "telemesh/fleet/sending_policy.hpp"
#include "telemesh/fleet/terrain.hpp"
#include "telemesh/fleet/uplink.hpp"
#include "telemesh/storage/map_store.hpp"

namespace telemesh::fleet {

// "fleet:ingest:<robot>" and "fleet:segmented:<robot>"; groups "segment" and "reconstruct".
std::string IngestStream(std::uint32_t robot);
std::string SegmentedStream(std::uint32_t robot);
inline constexpr const char* kSegmentGroup = "segment";
inline constexpr const char* kReconstructGroup = "reconstruct";

// The message a segmentation worker passes on: the uplink bytes unchanged and one ground flag per
// Lidar point ("TMSG", docs/fleet.md). A robot's end of stream ("TMEN") travels the same streams.
struct SegmentedView {
  bool end_of_stream = false;
  std::uint32_t robot = 0;
  std::uint64_t seq = 0;                 // the frame's, or the end's (one past the last frame)
  std::span<const std::uint8_t> uplink;  // into the parsed bytes
  std::vector<std::uint8_t> ground;      // kGroundLabel / kNonGroundLabel per point
};
void WriteSegmented(std::span<const std::uint8_t> uplink, std::uint32_t robot, std::uint64_t seq,
                    std::span<const std::uint8_t> ground, std::vector<std::uint8_t>& out);
void WriteEndOfStream(std::uint32_t robot, std::uint64_t seq, std::vector<std::uint8_t>& out);
// Checks the framing and sizes (errors name the field and value); the uplink is not decoded.
Expected<SegmentedView> ParseSegmented(std::span<const std::uint8_t> bytes);

struct RobotClientConfig {
  UplinkConfig uplink;
  double image_hz = 2;       // camera images sent per second at most (0: none); the texture's rate
  std::size_t maxlen = 600;  // the ingest stream's bound (a minute at 10 Hz)
  // Lidar intensity is about 40 % of a compressed HDL-32E revolution and the map does not use it
  // (colour comes from the cameras): off by default.
  bool send_intensity = false;
};

struct RobotClientStats {
  std::uint64_t frames = 0, images = 0, bytes = 0;
  double encode_ms = 0;                // summed
  double first_t_s = 0, last_t_s = 0;  // robot clock of the first and last frame sent
};

// Publishes one robot's frames. Its sequence continues after the last one the store saw from this
// robot id, so a robot that reconnects resumes its stream instead of repeating scan ids.
class RobotClient {
 public:
  // `store` registers the robot (metadata "robot:<id>:next_seq") so that workers find its stream.
  static Expected<std::unique_ptr<RobotClient>> Create(RobotSource& source, Broker& broker,
                                                       storage::MapStore& store,
                                                       const RobotClientConfig& config = {});
  // Reads and publishes the next frame; false at the end of the source (the end of stream is
  // then published).
  Expected<bool> Step();
  const RobotClientStats& stats() const { return stats_; }
  std::uint32_t robot() const { return robot_; }

 private:
  RobotClient() = default;
  RobotSource* source_ = nullptr;
  Broker* broker_ = nullptr;
  storage::MapStore* store_ = nullptr;
  RobotClientConfig config_;
  std::uint32_t robot_ = 0;
  std::uint64_t next_seq_ = 0;
  double last_image_t_ = -1e30;
  RobotFrame frame_;
  RobotClientStats stats_;
};

enum class WorkerRole : std::uint8_t { kSegment, kReconstruct };

struct WorkerConfig {
  WorkerRole role = WorkerRole::kSegment;
  std::string consumer = "worker";  // unique per worker process/thread within its group
  int block_ms = 200;               // a Read waits this long for work
  int claim_idle_ms = 10000;        // entries pending longer (a dead worker's) are taken over
  int claim_every_ms = 1000;
  std::uint64_t max_deliveries = 4;  // an entry delivered more often goes to the dead letters
  int robots_every_ms = 1000;        // how often the robots' streams are looked up
  std::size_t segmented_maxlen = 600;
  double revolution_s = 0.1;  // Lidar revolution (motion during the sweep)
  // Reconstruction keeps the points within this horizontal distance of the robot (0: all). The
  // HDL-32E reaches 100 m, where its rings are metres apart; every node a scan touches is a state
  // to store, so this bounds a scan's cost (40 m: about 45 nodes instead of about 105).
  double max_range_m = 40.0;
  GroundConfig ground;
  TerrainConfig terrain;
  SendingPolicyConfig policy;
  // Refresh every changed node's view: the baseline that the sending policy's traffic is measured
  // against.
  bool send_every_update = false;
};

struct WorkerStats {
  std::uint64_t scans = 0;  // entries processed (frames; ends counted apart)
  std::uint64_t ends = 0;
  std::uint64_t dead_letters = 0;
  std::uint64_t claimed = 0;  // entries taken over from other consumers
  std::uint64_t nodes_applied = 0, already_applied = 0, conflicts = 0;
  std::uint64_t views = 0, view_bytes = 0;  // viewer payloads written
  double process_ms = 0;  // summed over scans: segmentation (role segment) or reconstruction
  double store_ms = 0;    // of process_ms: map store reads and writes
};

class Worker {
 public:
  // `broker` and `store` are borrowed and must outlive the worker.
  Worker(const WorkerConfig& config, Broker& broker, storage::MapStore& store);
  ~Worker();
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  // One round: look up new robots, take over stale entries, read and process what came (waiting
  // up to block_ms). Returns the entries handled. Errors are the broker's or the store's; a bad
  // message is dead-lettered, not an error.
  Expected<std::size_t> Poll();
  const WorkerStats& stats() const;
  // Entries not yet processed by this worker's group over every known robot's stream.
  Expected<std::uint64_t> Lag();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The map's viewer payload version of a node ("TMND" node_version), or 0 when `view` is empty or
// not a node.
std::uint64_t ViewVersion(std::span<const std::uint8_t> view);

}  // namespace telemesh::fleet
