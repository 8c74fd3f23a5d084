// The fleet map's payloads of the kMapUpdate message (docs/wire-format.md, "Fleet map nodes"):
// one map node ("TMND": coloured points, a texture JPEG, a vertex buffer and an index buffer, each
// part zlib-compressed, seed 003 Figure 4) and the robots' state ("TMFR"). The same node bytes are
// what the map store keeps per node.
//
// The decoders distrust their input: every size is checked before use, errors (kCorrupt,
// kOutOfRange, kUnsupported) name the field and its value. Functions are reentrant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::codec {

inline constexpr std::uint32_t kMapNodeMagic = 0x444E'4D54;      // "TMND" in little-endian bytes
inline constexpr std::uint32_t kFleetRobotsMagic = 0x5246'4D54;  // "TMFR"
inline constexpr std::uint8_t kMapNodeVersion = 1;
inline constexpr std::uint8_t kFleetRobotsVersion = 1;
inline constexpr std::size_t kMapNodeHeaderSize = 40;
inline constexpr std::size_t kMapNodePartHeaderSize = 12;
inline constexpr std::size_t kFleetRobotsHeaderSize = 12;
inline constexpr std::size_t kFleetRobotSize = 48;

enum class NodePart : std::uint8_t { kPoints = 1, kTexture = 2, kVertices = 3, kIndices = 4 };
enum class NodeCompression : std::uint8_t { kNone = 0, kZlib = 1, kJpeg = 2 };

// One map node. Coordinates are node-local: x - ix * size_m, y - iy * size_m, z - origin_z. A part
// is present when its arrays are non-empty (points: point_xyz; vertices; indices; texture_jpeg).
struct MapNode {
  std::int32_t ix = 0, iy = 0;
  float size_m = 12.7f;  // > 0, finite
  std::uint64_t node_version = 0;
  double origin_z = 0;
  bool removed = false;                    // no parts
  std::vector<float> point_xyz;            // 3 per point
  std::vector<std::uint8_t> point_rgb;     // 3 per point
  std::vector<std::uint8_t> texture_jpeg;  // baseline JPEG seen from above, row 0 the north edge
  std::vector<float> vertices;             // 5 per vertex: x y z u v
  std::vector<std::uint32_t> indices;      // 3 per triangle, counter-clockwise seen from above
};

struct MapNodeEncodeOptions {
  int zlib_level = 6;    // 1-9
  bool compress = true;  // false: parts stored raw (compression 0)
};

// Replaces `out` with the payload (its allocation is kept). kInvalidArgument for a bad size_m or
// origin_z, arrays not a multiple of 3 / 5 or of different point counts, an index >= the vertex
// count, a removed node with parts, or a texture that does not start with a JPEG SOI marker.
Status WriteMapNode(const MapNode& node, std::vector<std::uint8_t>& out,
                    const MapNodeEncodeOptions& options = {});

struct MapNodeLimits {
  std::uint32_t max_raw_bytes = 64u << 20;  // per part
};

// Decodes into `out`, reusing its allocations. Refuses unknown versions, kinds and compressions, a
// kind listed twice, sizes that disagree with counts, indices >= the vertex count, non-finite
// coordinates and trailing bytes.
Status DecodeMapNode(std::span<const std::uint8_t> payload, MapNode& out,
                     const MapNodeLimits& limits = {});

// ------------------------------------------------------------------------------------------------
// The robots' state, a few times a second.

struct FleetRobotState {
  std::uint32_t robot = 0;
  double t_s = 0;
  double x = 0, y = 0, z = 0;  // base_link in the map's ENU frame, metres
  double yaw_rad = 0;          // heading of base_link x from east, counter-clockwise
  friend bool operator==(const FleetRobotState&, const FleetRobotState&) = default;
};

inline constexpr std::uint32_t kMaxFleetRobots = 4096;

// kInvalidArgument for more than kMaxFleetRobots robots or a non-finite value.
Status WriteFleetRobots(std::span<const FleetRobotState> robots, std::vector<std::uint8_t>& out);
Status ParseFleetRobots(std::span<const std::uint8_t> payload, std::vector<FleetRobotState>& out);

// kMapNodeMagic, kFleetRobotsMagic, or 0.
std::uint32_t FleetPayloadMagic(std::span<const std::uint8_t> payload);

}  // namespace telemesh::codec
