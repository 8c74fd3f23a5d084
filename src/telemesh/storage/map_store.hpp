// The map store: per map node (ix, iy) a version, the reconstruct worker's private merge state and
// the node's viewer payload (opaque bytes here), updated idempotently by scan id; region lists, a
// store-wide change sequence for live viewers, robots' latest state and map metadata. Two backends
// on the same semantics: a SQLite file (WAL mode, the one-machine default) and Redis (the cluster).
// Layouts, the Lua script and the schema: docs/fleet.md "Cluster".
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::storage {

struct NodeRecord {
  std::int32_t ix = 0, iy = 0;
  std::uint64_t version = 0;  // 0: the node has never been written
  std::uint64_t seq = 0;      // the change sequence of its last update
  std::vector<std::uint8_t> state, view;
};

struct NodeVersion {
  std::int32_t ix = 0, iy = 0;
  std::uint64_t version = 0;
  std::uint64_t seq = 0;
  friend bool operator==(const NodeVersion&, const NodeVersion&) = default;
};

struct Changes {
  std::uint64_t seq = 0;           // the store's current change sequence
  std::vector<NodeVersion> nodes;  // nodes whose last change is after the asked seq, by seq
};

struct RobotRecord {
  std::uint32_t robot = 0;
  std::vector<std::uint8_t> state;
};

enum class ApplyResult {
  kApplied,          // the update was stored; the node's version is expected_version + 1
  kAlreadyApplied,   // this update id was applied to this node before: nothing changed
  kVersionConflict,  // another update came first: re-read the node, merge again, retry
};

struct MapStoreOptions {
  // Applied update ids are kept per node and robot as a high-water mark (the highest scan seq
  // applied) plus the seqs applied within `applied_window` below it. An id at or below
  // high - window counts as applied: exact while a robot's scans reach a node at most `window`
  // scans out of order (workers take a robot's stream in order; redelivery repeats an old id).
  std::uint64_t applied_window = 1024;
  int busy_timeout_ms = 5000;  // SQLite: wait for another process's write lock
};

// Thread-safe: one object may serve several threads (SQLite serializes on one connection; Redis
// holds one connection behind a mutex). Several processes may share one file or one Redis.
class MapStore {
 public:
  virtual ~MapStore() = default;

  // The node, or version 0 and empty blobs when it was never written.
  virtual Expected<NodeRecord> Get(std::int32_t ix, std::int32_t iy) = 0;

  // Atomically: if `update_id` ("robot:seq", e.g. "2:1043") was applied to this node,
  // kAlreadyApplied; else if the node's version is not `expected_version`, kVersionConflict; else
  // stores state and view, sets version = expected_version + 1, records the id and bumps the change
  // sequence. An id that is not "robot:seq" is an kInvalidArgument error naming it.
  virtual Expected<ApplyResult> Apply(std::int32_t ix, std::int32_t iy, std::string_view update_id,
                                      std::uint64_t expected_version,
                                      std::span<const std::uint8_t> state,
                                      std::span<const std::uint8_t> view) = 0;

  // Nodes with min_ix <= ix <= max_ix and min_iy <= iy <= max_iy (inclusive), sorted by (ix, iy).
  virtual Expected<std::vector<NodeVersion>> List(std::int32_t min_ix, std::int32_t min_iy,
                                                  std::int32_t max_ix, std::int32_t max_iy) = 0;

  // Nodes changed after `seq` (each once, at its latest change) and the current sequence; start
  // with 0, then pass the returned seq.
  virtual Expected<Changes> ChangesSince(std::uint64_t seq) = 0;

  virtual Status PutRobot(std::uint32_t robot, std::span<const std::uint8_t> state) = 0;
  virtual Expected<std::vector<RobotRecord>> Robots() = 0;  // sorted by robot id

  virtual Status PutMeta(std::string_view key, std::string_view value) = 0;
  // The value, or nullopt when the key was never set.
  virtual Expected<std::optional<std::string>> GetMeta(std::string_view key) = 0;
};

// A SQLite file (created with its parent folder's permission if absent) or, for "redis://...", a
// Redis server. Errors name the path or URL.
Expected<std::unique_ptr<MapStore>> OpenMapStore(std::string_view url_or_path,
                                                 const MapStoreOptions& options = {});

// "robot:seq" into its parts; false when the text is not two decimal numbers around a colon.
bool ParseUpdateId(std::string_view id, std::uint32_t& robot, std::uint64_t& seq);

}  // namespace telemesh::storage
