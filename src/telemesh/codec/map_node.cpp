// Map node payload (docs/wire-format.md, "Fleet map nodes"), little-endian:
//   0 magic u32 "TMND" · 4 version u8 · 5 flags u8 (bit 0 removed) · 6 reserved u16 · 8 ix i32 ·
//   12 iy i32 · 16 size_m f32 · 20 part_count u32 · 24 node_version u64 · 32 origin_z f64 ·
//   40 parts: kind u8 · compression u8 · reserved u16 · raw_size u32 · stored_size u32 · bytes
// Robots' state: 0 magic u32 "TMFR" · 4 version u8 · 5 reserved u8 · 6 reserved u16 ·
//   8 robot_count u32 · 12 per robot: robot u32 · reserved u32 · t_s x y z yaw_rad f64
#include "telemesh/codec/map_node.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <zlib.h>

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

constexpr std::uint8_t kNodeFlagRemoved = 1u << 0;

Unexpected NodeCorrupt(std::string message) {
  return MakeError(ErrorCode::kCorrupt, "map node: " + std::move(message));
}
Unexpected NodeInvalid(std::string message) {
  return MakeError(ErrorCode::kInvalidArgument, "map node: " + std::move(message));
}

const char* NodePartName(std::uint8_t kind) {
  switch (kind) {
    case 1:
      return "points";
    case 2:
      return "texture";
    case 3:
      return "vertices";
    case 4:
      return "indices";
  }
  return "unknown";
}

void NodeAppendU32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  const std::size_t at = b.size();
  b.resize(at + 4);
  Store32(b.data() + at, v);
}
void NodeAppendF32s(std::vector<std::uint8_t>& b, std::span<const float> v) {
  const std::size_t at = b.size();
  b.resize(at + 4 * v.size());
  for (std::size_t i = 0; i < v.size(); ++i) StoreF32(b.data() + at + 4 * i, v[i]);
}

// Appends one part: its header, then `raw` as it is (none, jpeg) or as one zlib stream.
Status NodeAppendPart(NodePart kind, std::span<const std::uint8_t> raw, NodeCompression compression,
                      int level, std::vector<std::uint8_t>& out) {
  if (raw.size() > 0xFFFF'FFFFu)
    return NodeInvalid(fmt::format("a part of {} bytes is above 4 GiB", raw.size()));
  const std::size_t at = out.size();
  out.resize(at + kMapNodePartHeaderSize);
  std::size_t stored = raw.size();
  if (compression == NodeCompression::kZlib) {
    uLongf dest = compressBound(static_cast<uLong>(raw.size()));
    out.resize(at + kMapNodePartHeaderSize + dest);
    if (compress2(out.data() + at + kMapNodePartHeaderSize, &dest, raw.data(),
                  static_cast<uLong>(raw.size()), level) != Z_OK) {
      return MakeError(ErrorCode::kInternal, "map node: zlib compress2 failed");
    }
    stored = dest;
    out.resize(at + kMapNodePartHeaderSize + stored);
  } else {
    out.insert(out.end(), raw.begin(), raw.end());
  }
  std::uint8_t* h = out.data() + at;
  h[0] = static_cast<std::uint8_t>(kind);
  h[1] = static_cast<std::uint8_t>(compression);
  h[2] = h[3] = 0;
  Store32(h + 4, static_cast<std::uint32_t>(raw.size()));
  Store32(h + 8, static_cast<std::uint32_t>(stored));
  return {};
}

Status NodeCheckFinite(std::span<const float> v, const char* field) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i]))
      return NodeCorrupt(fmt::format("{}[{}]: {} is not finite", field, i, v[i]));
  }
  return {};
}

}  // namespace

std::uint32_t FleetPayloadMagic(std::span<const std::uint8_t> payload) {
  if (payload.size() < 4) return 0;
  const std::uint32_t m = Load32(payload.data());
  return m == kMapNodeMagic || m == kFleetRobotsMagic ? m : 0;
}

Status WriteMapNode(const MapNode& node, std::vector<std::uint8_t>& out,
                    const MapNodeEncodeOptions& options) {
  if (!(node.size_m > 0) || !std::isfinite(node.size_m)) {
    return NodeInvalid(fmt::format("size_m {} is not a positive size", node.size_m));
  }
  if (!std::isfinite(node.origin_z))
    return NodeInvalid(fmt::format("origin_z {} is not finite", node.origin_z));
  if (node.point_xyz.size() % 3 != 0 || node.point_rgb.size() != node.point_xyz.size()) {
    return NodeInvalid(fmt::format("{} point coordinates and {} colour bytes are not 3 per point",
                                   node.point_xyz.size(), node.point_rgb.size()));
  }
  if (node.vertices.size() % 5 != 0) {
    return NodeInvalid(fmt::format("{} vertex floats are not 5 per vertex", node.vertices.size()));
  }
  if (node.indices.size() % 3 != 0) {
    return NodeInvalid(fmt::format("{} indices are not 3 per triangle", node.indices.size()));
  }
  const std::size_t nv = node.vertices.size() / 5;
  for (std::size_t i = 0; i < node.indices.size(); ++i) {
    if (node.indices[i] >= nv) {
      return NodeInvalid(
          fmt::format("indices[{}]: {} is not below the vertex count {}", i, node.indices[i], nv));
    }
  }
  if (!node.texture_jpeg.empty() && (node.texture_jpeg.size() < 2 || node.texture_jpeg[0] != 0xFF ||
                                     node.texture_jpeg[1] != 0xD8)) {
    return NodeInvalid("texture does not start with a JPEG SOI marker");
  }
  const bool any = !node.point_xyz.empty() || !node.texture_jpeg.empty() ||
                   !node.vertices.empty() || !node.indices.empty();
  if (node.removed && any) return NodeInvalid("a removed node carries parts");
  const int level = std::clamp(options.zlib_level, 1, 9);
  const NodeCompression zc = options.compress ? NodeCompression::kZlib : NodeCompression::kNone;

  out.assign(kMapNodeHeaderSize, 0);
  std::uint8_t* h = out.data();
  Store32(h, kMapNodeMagic);
  h[4] = kMapNodeVersion;
  h[5] = node.removed ? kNodeFlagRemoved : 0;
  Store32(h + 8, static_cast<std::uint32_t>(node.ix));
  Store32(h + 12, static_cast<std::uint32_t>(node.iy));
  StoreF32(h + 16, node.size_m);
  Store64(h + 24, node.node_version);
  StoreF64(h + 32, node.origin_z);
  std::uint32_t parts = 0;
  std::vector<std::uint8_t> raw;
  if (!node.point_xyz.empty()) {
    const std::size_t n = node.point_xyz.size() / 3;
    raw.clear();
    raw.reserve(4 + 15 * n);
    NodeAppendU32(raw, static_cast<std::uint32_t>(n));
    NodeAppendF32s(raw, node.point_xyz);
    raw.insert(raw.end(), node.point_rgb.begin(), node.point_rgb.end());
    TELEMESH_RETURN_IF_ERROR(NodeAppendPart(NodePart::kPoints, raw, zc, level, out));
    ++parts;
  }
  if (!node.texture_jpeg.empty()) {
    TELEMESH_RETURN_IF_ERROR(
        NodeAppendPart(NodePart::kTexture, node.texture_jpeg, NodeCompression::kJpeg, level, out));
    ++parts;
  }
  if (!node.vertices.empty()) {
    raw.clear();
    NodeAppendU32(raw, static_cast<std::uint32_t>(nv));
    NodeAppendF32s(raw, node.vertices);
    TELEMESH_RETURN_IF_ERROR(NodeAppendPart(NodePart::kVertices, raw, zc, level, out));
    ++parts;
  }
  if (!node.indices.empty()) {
    raw.clear();
    raw.resize(4 + 4 * node.indices.size());
    Store32(raw.data(), static_cast<std::uint32_t>(node.indices.size() / 3));
    for (std::size_t i = 0; i < node.indices.size(); ++i)
      Store32(raw.data() + 4 + 4 * i, node.indices[i]);
    TELEMESH_RETURN_IF_ERROR(NodeAppendPart(NodePart::kIndices, raw, zc, level, out));
    ++parts;
  }
  Store32(out.data() + 20, parts);
  return {};
}

Status DecodeMapNode(std::span<const std::uint8_t> payload, MapNode& out,
                     const MapNodeLimits& limits) {
  if (payload.size() < kMapNodeHeaderSize) {
    return NodeCorrupt(fmt::format("{} bytes is shorter than its {}-byte header", payload.size(),
                                   kMapNodeHeaderSize));
  }
  const std::uint8_t* h = payload.data();
  if (Load32(h) != kMapNodeMagic) {
    return NodeCorrupt(
        fmt::format("magic: 0x{:08X} is not 0x{:08X} (\"TMND\")", Load32(h), kMapNodeMagic));
  }
  if (h[4] != kMapNodeVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("map node: version: {} is not {}", h[4], kMapNodeVersion));
  }
  if ((h[5] & ~kNodeFlagRemoved) != 0)
    return NodeCorrupt(fmt::format("flags: 0x{:02X} has unknown bits", h[5]));
  if (Load16(h + 6) != 0) return NodeCorrupt(fmt::format("reserved: {} is not 0", Load16(h + 6)));
  out.ix = static_cast<std::int32_t>(Load32(h + 8));
  out.iy = static_cast<std::int32_t>(Load32(h + 12));
  out.size_m = LoadF32(h + 16);
  if (!(out.size_m > 0) || !std::isfinite(out.size_m)) {
    return NodeCorrupt(fmt::format("size_m: {} is not a positive size", out.size_m));
  }
  const std::uint32_t parts = Load32(h + 20);
  out.node_version = Load64(h + 24);
  out.origin_z = LoadF64(h + 32);
  if (!std::isfinite(out.origin_z))
    return NodeCorrupt(fmt::format("origin_z: {} is not finite", out.origin_z));
  out.removed = (h[5] & kNodeFlagRemoved) != 0;
  if (parts > 4) return NodeCorrupt(fmt::format("part_count: {} is not 0-4", parts));
  if (out.removed && parts != 0) {
    return NodeCorrupt(fmt::format("part_count: {} on a removed node (must be 0)", parts));
  }
  out.point_xyz.clear();
  out.point_rgb.clear();
  out.texture_jpeg.clear();
  out.vertices.clear();
  out.indices.clear();
  std::vector<std::uint8_t> raw;
  bool seen[5] = {};
  std::size_t at = kMapNodeHeaderSize;
  for (std::uint32_t i = 0; i < parts; ++i) {
    if (payload.size() - at < kMapNodePartHeaderSize) {
      return NodeCorrupt(fmt::format("part {}: header at byte {} runs past the end ({} bytes)", i,
                                     at, payload.size()));
    }
    const std::uint8_t* p = payload.data() + at;
    const std::uint8_t kind = p[0], comp = p[1];
    const std::uint32_t raw_size = Load32(p + 4), stored_size = Load32(p + 8);
    if (kind < 1 || kind > 4)
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("map node: part {}: kind: {} is not 1-4", i, kind));
    const char* name = NodePartName(kind);
    if (seen[kind])
      return NodeCorrupt(fmt::format("part {}: kind {} ({}) is listed twice", i, kind, name));
    seen[kind] = true;
    if (comp > 2) {
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("map node: {} part: compression: {} is not 0-2", name, comp));
    }
    if ((kind == 2) != (comp == 2)) {
      return NodeCorrupt(
          fmt::format("{} part: compression: {} is not allowed ({})", name, comp,
                      kind == 2 ? "the texture must be 2, jpeg" : "jpeg is for the texture only"));
    }
    if (Load16(p + 2) != 0)
      return NodeCorrupt(fmt::format("{} part: reserved: {} is not 0", name, Load16(p + 2)));
    if (raw_size > limits.max_raw_bytes) {
      return MakeError(ErrorCode::kOutOfRange,
                       fmt::format("map node: {} part: raw_size: {} exceeds the limit of {}", name,
                                   raw_size, limits.max_raw_bytes));
    }
    at += kMapNodePartHeaderSize;
    if (stored_size > payload.size() - at) {
      return NodeCorrupt(fmt::format("{} part: stored_size: {} bytes but {} left", name,
                                     stored_size, payload.size() - at));
    }
    if (comp != 1 && stored_size != raw_size) {
      return NodeCorrupt(
          fmt::format("{} part: stored_size {} differs from raw_size {} without zlib", name,
                      stored_size, raw_size));
    }
    const std::span<const std::uint8_t> stored = payload.subspan(at, stored_size);
    at += stored_size;
    if (kind == 2) {
      if (raw_size < 2 || stored[0] != 0xFF || stored[1] != 0xD8) {
        return NodeCorrupt("texture part: does not start with a JPEG SOI marker");
      }
      out.texture_jpeg.assign(stored.begin(), stored.end());
      continue;
    }
    std::span<const std::uint8_t> body = stored;
    if (comp == 1) {
      raw.resize(raw_size);
      uLongf dest = raw_size;
      uLong src = stored_size;
      const int rc = uncompress2(raw.data(), &dest, stored.data(), &src);
      if (rc != Z_OK || dest != raw_size || src != stored_size) {
        return NodeCorrupt(
            fmt::format("{} part: zlib stream of {} bytes does not inflate to raw_size {} "
                        "(zlib {}, {} bytes out, {} bytes read)",
                        name, stored_size, raw_size, rc, dest, src));
      }
      body = raw;
    }
    if (body.size() < 4)
      return NodeCorrupt(fmt::format("{} part: raw_size: {} lacks its count", name, raw_size));
    const std::uint64_t n = Load32(body.data());
    const std::uint64_t per = kind == 1 ? 15 : kind == 3 ? 20 : 12;
    if (n * per + 4 != body.size()) {
      return NodeCorrupt(fmt::format("{} part: count {} needs {} bytes, raw_size is {}", name, n,
                                     n * per + 4, body.size()));
    }
    const std::uint8_t* d = body.data() + 4;
    if (kind == 1) {
      out.point_xyz.resize(3 * n);
      for (std::size_t k = 0; k < 3 * n; ++k) out.point_xyz[k] = LoadF32(d + 4 * k);
      out.point_rgb.assign(d + 12 * n, d + 15 * n);
      TELEMESH_RETURN_IF_ERROR(NodeCheckFinite(out.point_xyz, "points"));
    } else if (kind == 3) {
      out.vertices.resize(5 * n);
      for (std::size_t k = 0; k < 5 * n; ++k) out.vertices[k] = LoadF32(d + 4 * k);
      TELEMESH_RETURN_IF_ERROR(NodeCheckFinite(out.vertices, "vertices"));
    } else {
      out.indices.resize(3 * n);
      for (std::size_t k = 0; k < 3 * n; ++k) out.indices[k] = Load32(d + 4 * k);
    }
  }
  if (at != payload.size()) {
    return NodeCorrupt(fmt::format("{} trailing bytes after the last part", payload.size() - at));
  }
  const std::size_t nv = out.vertices.size() / 5;
  for (std::size_t k = 0; k < out.indices.size(); ++k) {
    if (out.indices[k] >= nv) {
      return NodeCorrupt(
          fmt::format("indices[{}]: {} is not below the vertex count {}", k, out.indices[k], nv));
    }
  }
  return {};
}

Status WriteFleetRobots(std::span<const FleetRobotState> robots, std::vector<std::uint8_t>& out) {
  if (robots.size() > kMaxFleetRobots) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("fleet robots: {} robots exceed {}",
                                                              robots.size(), kMaxFleetRobots));
  }
  out.assign(kFleetRobotsHeaderSize + kFleetRobotSize * robots.size(), 0);
  std::uint8_t* p = out.data();
  Store32(p, kFleetRobotsMagic);
  p[4] = kFleetRobotsVersion;
  Store32(p + 8, static_cast<std::uint32_t>(robots.size()));
  for (std::size_t i = 0; i < robots.size(); ++i) {
    const FleetRobotState& r = robots[i];
    const double v[5] = {r.t_s, r.x, r.y, r.z, r.yaw_rad};
    std::uint8_t* q = p + kFleetRobotsHeaderSize + kFleetRobotSize * i;
    Store32(q, r.robot);
    for (int k = 0; k < 5; ++k) {
      if (!std::isfinite(v[k])) {
        return MakeError(
            ErrorCode::kInvalidArgument,
            fmt::format("fleet robots: robot {}: a value {} is not finite", r.robot, v[k]));
      }
      StoreF64(q + 8 + 8 * k, v[k]);
    }
  }
  return {};
}

Status ParseFleetRobots(std::span<const std::uint8_t> payload, std::vector<FleetRobotState>& out) {
  auto corrupt = [](std::string m) { return MakeError(ErrorCode::kCorrupt, "fleet robots: " + m); };
  if (payload.size() < kFleetRobotsHeaderSize) {
    return corrupt(fmt::format("{} bytes is shorter than its {}-byte header", payload.size(),
                               kFleetRobotsHeaderSize));
  }
  const std::uint8_t* h = payload.data();
  if (Load32(h) != kFleetRobotsMagic) {
    return corrupt(
        fmt::format("magic: 0x{:08X} is not 0x{:08X} (\"TMFR\")", Load32(h), kFleetRobotsMagic));
  }
  if (h[4] != kFleetRobotsVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("fleet robots: version: {} is not {}", h[4], kFleetRobotsVersion));
  }
  if (h[5] != 0 || Load16(h + 6) != 0) return corrupt("reserved bytes 5-7 are not 0");
  const std::uint32_t n = Load32(h + 8);
  if (n > kMaxFleetRobots) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("fleet robots: robot_count: {} exceeds {}", n, kMaxFleetRobots));
  }
  const std::size_t need = kFleetRobotsHeaderSize + kFleetRobotSize * n;
  if (payload.size() != need) {
    return corrupt(fmt::format("robot_count: {} robots need {} bytes, the payload has {}", n, need,
                               payload.size()));
  }
  out.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* q = h + kFleetRobotsHeaderSize + kFleetRobotSize * i;
    FleetRobotState& r = out[i];
    r.robot = Load32(q);
    if (Load32(q + 4) != 0) return corrupt(fmt::format("robots[{}]: reserved is not 0", i));
    double* v[5] = {&r.t_s, &r.x, &r.y, &r.z, &r.yaw_rad};
    static constexpr const char* kNames[5] = {"t_s", "x", "y", "z", "yaw_rad"};
    for (int k = 0; k < 5; ++k) {
      *v[k] = LoadF64(q + 8 + 8 * k);
      if (!std::isfinite(*v[k])) {
        return corrupt(fmt::format("robots[{}].{}: {} is not finite", i, kNames[k], *v[k]));
      }
    }
  }
  return {};
}

}  // namespace telemesh::codec
