// The payloads of the kMapUpdate message (docs/wire-format.md, "Map updates"): block mesh deltas
// of a growing map, and the scan's state (camera pose, trajectory, tracking, a small picture).
//
// A map update lists blocks, each by its key (3 x int32, the block's index in the map's grid) with
// an operation: added or changed (the block's version and its whole mesh as one geometry section,
// codec/mesh_codec.hpp, quantized in the block's own box) or removed. A message with the header
// flag kFlagSnapshot carries the whole map; with kFlagKeyframe too it starts one (the receiver
// clears its map first), without it it continues one that did not fit one message.
//
// The decoders distrust their input: every count and size is checked before it is used, errors
// (kCorrupt, kOutOfRange, kUnsupported) name the field and its value. One decoder per thread.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "telemesh/codec/mesh_codec.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh::codec {

inline constexpr std::uint32_t kMapUpdateMagic = 0x554D'4D54;  // "TMMU" in little-endian bytes
inline constexpr std::uint32_t kScanStateMagic = 0x5353'4D54;  // "TMSS"
inline constexpr std::uint8_t kMapUpdateVersion = 1;
inline constexpr std::size_t kMapUpdateHeaderSize = 24;
inline constexpr std::size_t kMapBlockHeaderSize = 28;
inline constexpr std::size_t kScanStateHeaderSize = 116;

struct MapBlockKey {
  std::int32_t x = 0, y = 0, z = 0;
  friend bool operator==(const MapBlockKey&, const MapBlockKey&) = default;
  friend auto operator<=>(const MapBlockKey&, const MapBlockKey&) = default;
};

enum class BlockOp : std::uint8_t { kAdded = 1, kChanged = 2, kRemoved = 3 };

// What the update's header says about the map.
struct MapUpdateInfo {
  float voxel_m = 0;                // > 0, finite
  std::uint16_t block_voxels = 8;   // a block's edge in voxels (1-1024)
  std::uint64_t store_version = 0;  // the sender's store version after this update
};

// One block of an update; `geometry` (added, changed) points at an encoded geometry section.
struct MapBlockEntry {
  MapBlockKey key;
  BlockOp op = BlockOp::kAdded;
  std::uint64_t version = 0;
  std::span<const std::uint8_t> geometry;
};

// Bytes of an update holding `entries`.
std::size_t MapUpdateSize(std::span<const MapBlockEntry> entries);
// Replaces `out` with the payload (its allocation is kept). kInvalidArgument for a bad voxel size,
// a removed entry with geometry, an added/changed one without, or a key listed twice.
Status WriteMapUpdate(const MapUpdateInfo& info, std::span<const MapBlockEntry> entries,
                      std::vector<std::uint8_t>& out);

struct MapUpdateLimits {
  std::uint32_t max_blocks = 1u << 20;
  GeometryLimits geometry;  // per block
};

// The framing of an update, validated (header, entry sizes, distinct keys, ops), its geometry
// sections not decoded: what a relay or a recorder may look at.
struct MapUpdateView {
  MapUpdateInfo info;
  std::vector<MapBlockEntry> entries;  // point into the parsed payload
};
Expected<MapUpdateView> ParseMapUpdate(std::span<const std::uint8_t> payload,
                                       const MapUpdateLimits& limits = {});

struct DecodedBlock {
  MapBlockKey key;
  BlockOp op = BlockOp::kAdded;
  std::uint64_t version = 0;
  TriangleMesh mesh;  // added, changed: positions (map frame, metres), triangles, colours if sent
};
struct DecodedMapUpdate {
  MapUpdateInfo info;
  std::vector<DecodedBlock> blocks;  // in the update's order
};

// Decodes whole updates (every geometry section; draco is refused: a map update is untrusted).
class MapUpdateDecoder {
 public:
  Status Decode(std::span<const std::uint8_t> payload, DecodedMapUpdate& out,
                const MapUpdateLimits& limits = {});

 private:
  GeometryDecoder geometry_;
};

// ------------------------------------------------------------------------------------------------
// The scan's state, a few times a second.

enum class TrackingState : std::uint8_t { kOk = 0, kLost = 1, kRelocalised = 2 };

struct ScanState {
  std::uint64_t frame_index = 0;
  TrackingState tracking = TrackingState::kOk;
  bool paused = false;  // integration paused by a viewer's Control "pause"
  bool fused = false;   // this frame went into the map
  // The camera's pose in the map frame, row-major 4x4 (a rigid transform), and its pinhole
  // intrinsics (for the frustum): fx fy cx cy in pixels of a width x height image.
  float T_world_cam[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  float fx = 0, fy = 0, cx = 0, cy = 0;
  std::uint16_t width = 0, height = 0;
  std::uint32_t frames_fused = 0, frames_lost = 0;
  std::vector<float> trajectory;   // camera centres so far, x y z each (decimated by the sender)
  std::vector<std::uint8_t> jpeg;  // the current colour image, downscaled; empty when not sent
};

struct ScanStateLimits {
  std::uint32_t max_trajectory = 1u << 16;  // points
  std::uint32_t max_jpeg_bytes = 4u << 20;
};

// Replaces `out` with the payload. kInvalidArgument for a trajectory whose size is not 3n, a
// non-finite pose, or a JPEG that does not start with its SOI marker.
Status WriteScanState(const ScanState& state, std::vector<std::uint8_t>& out);
// Parses into `out`, reusing its allocations.
Status ParseScanState(std::span<const std::uint8_t> payload, ScanState& out,
                      const ScanStateLimits& limits = {});

// The payload's kind from its first four bytes: kMapUpdateMagic, kScanStateMagic, or 0.
std::uint32_t MapPayloadMagic(std::span<const std::uint8_t> payload);

}  // namespace telemesh::codec
