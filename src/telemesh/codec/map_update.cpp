// Map update payload (docs/wire-format.md, "Map updates"), little-endian:
//   0 magic u32 "TMMU" · 4 version u8 · 5 reserved u8 (0) · 6 block_voxels u16 · 8 voxel_m f32 ·
//   12 block_count u32 · 16 store_version u64 · then block_count blocks:
//   0 x i32 · 4 y i32 · 8 z i32 · 12 op u8 · 13 reserved 3 bytes (0) · 16 version u64 ·
//   24 geometry_size u32 · 28 geometry section (0 bytes for removed)
// Scan state payload:
//   0 magic u32 "TMSS" · 4 version u8 · 5 tracking u8 · 6 flags u8 (bit 0 paused, bit 1 fused) ·
//   7 reserved u8 (0) · 8 frame_index u64 · 16 T_world_cam f32 x 16 · 80 fx fy cx cy f32 ·
//   96 width u16 · 98 height u16 · 100 frames_fused u32 · 104 frames_lost u32 ·
//   108 trajectory_points u32 · 112 jpeg_size u32 · 116 trajectory f32 x 3n · jpeg
#include "telemesh/codec/map_update.hpp"

#include <cmath>
#include <cstring>
#include <set>

#include <fmt/format.h>

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

constexpr std::uint8_t kStatePaused = 1u << 0;
constexpr std::uint8_t kStateFused = 1u << 1;

Unexpected CorruptMap(std::string message) {
  return MakeError(ErrorCode::kCorrupt, std::move(message));
}

std::string BlockKeyText(const MapBlockKey& k) {
  return fmt::format("({}, {}, {})", k.x, k.y, k.z);
}

std::string_view BlockOpName(BlockOp op) {
  switch (op) {
    case BlockOp::kAdded:
      return "added";
    case BlockOp::kChanged:
      return "changed";
    case BlockOp::kRemoved:
      return "removed";
  }
  return "unknown";
}

}  // namespace

std::uint32_t MapPayloadMagic(std::span<const std::uint8_t> payload) {
  if (payload.size() < 4) return 0;
  const std::uint32_t m = Load32(payload.data());
  return m == kMapUpdateMagic || m == kScanStateMagic ? m : 0;
}

std::size_t MapUpdateSize(std::span<const MapBlockEntry> entries) {
  std::size_t n = kMapUpdateHeaderSize;
  for (const auto& e : entries) n += kMapBlockHeaderSize + e.geometry.size();
  return n;
}

Status WriteMapUpdate(const MapUpdateInfo& info, std::span<const MapBlockEntry> entries,
                      std::vector<std::uint8_t>& out) {
  if (!(info.voxel_m > 0) || !std::isfinite(info.voxel_m)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("map update: voxel_m {} is not a positive size", info.voxel_m));
  }
  if (info.block_voxels < 1 || info.block_voxels > 1024) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("map update: block_voxels {} is not 1-1024", info.block_voxels));
  }
  if (entries.size() > 0xFFFF'FFFFu) {
    return MakeError(ErrorCode::kInvalidArgument, "map update: more than 2^32 blocks");
  }
  std::set<MapBlockKey> seen;
  for (const auto& e : entries) {
    const bool removed = e.op == BlockOp::kRemoved;
    if (e.op != BlockOp::kAdded && e.op != BlockOp::kChanged && !removed) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("map update: block {}: op {} is not 1-3", BlockKeyText(e.key),
                                   static_cast<int>(e.op)));
    }
    if (removed != e.geometry.empty()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("map update: block {} {} {} geometry", BlockKeyText(e.key),
                                   BlockOpName(e.op), removed ? "carries" : "lacks"));
    }
    if (e.geometry.size() > 0xFFFF'FFFFu) {
      return MakeError(ErrorCode::kInvalidArgument, "map update: a geometry above 4 GiB");
    }
    if (!seen.insert(e.key).second) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("map update: block {} is listed twice", BlockKeyText(e.key)));
    }
  }
  out.assign(MapUpdateSize(entries), 0);
  std::uint8_t* p = out.data();
  Store32(p, kMapUpdateMagic);
  p[4] = kMapUpdateVersion;
  Store16(p + 6, info.block_voxels);
  StoreF32(p + 8, info.voxel_m);
  Store32(p + 12, static_cast<std::uint32_t>(entries.size()));
  Store64(p + 16, info.store_version);
  p += kMapUpdateHeaderSize;
  for (const auto& e : entries) {
    Store32(p, static_cast<std::uint32_t>(e.key.x));
    Store32(p + 4, static_cast<std::uint32_t>(e.key.y));
    Store32(p + 8, static_cast<std::uint32_t>(e.key.z));
    p[12] = static_cast<std::uint8_t>(e.op);
    Store64(p + 16, e.version);
    Store32(p + 24, static_cast<std::uint32_t>(e.geometry.size()));
    if (!e.geometry.empty())
      std::memcpy(p + kMapBlockHeaderSize, e.geometry.data(), e.geometry.size());
    p += kMapBlockHeaderSize + e.geometry.size();
  }
  return {};
}

Expected<MapUpdateView> ParseMapUpdate(std::span<const std::uint8_t> payload,
                                       const MapUpdateLimits& limits) {
  if (payload.size() < kMapUpdateHeaderSize) {
    return CorruptMap(fmt::format("map update: {} bytes is shorter than its {}-byte header",
                                  payload.size(), kMapUpdateHeaderSize));
  }
  const std::uint8_t* h = payload.data();
  if (Load32(h) != kMapUpdateMagic) {
    return CorruptMap(fmt::format("map update: magic: 0x{:08X} is not 0x{:08X} (\"TMMU\")",
                                  Load32(h), kMapUpdateMagic));
  }
  if (h[4] != kMapUpdateVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("map update: version: {} is not {}", h[4], kMapUpdateVersion));
  }
  if (h[5] != 0) return CorruptMap(fmt::format("map update: reserved byte 5 is {}, not 0", h[5]));
  MapUpdateView v;
  v.info.block_voxels = Load16(h + 6);
  v.info.voxel_m = LoadF32(h + 8);
  v.info.store_version = Load64(h + 16);
  const std::uint32_t count = Load32(h + 12);
  if (v.info.block_voxels < 1 || v.info.block_voxels > 1024) {
    return CorruptMap(
        fmt::format("map update: block_voxels: {} is not 1-1024", v.info.block_voxels));
  }
  if (!(v.info.voxel_m > 0) || !std::isfinite(v.info.voxel_m)) {
    return CorruptMap(
        fmt::format("map update: voxel_m: {} is not a positive size", v.info.voxel_m));
  }
  if (count > limits.max_blocks) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("map update: block_count: {} exceeds the limit of {}", count,
                                 limits.max_blocks));
  }
  // Each block needs its header: the count is checked against the bytes before anything is sized.
  const std::size_t body = payload.size() - kMapUpdateHeaderSize;
  if (static_cast<std::size_t>(count) * kMapBlockHeaderSize > body) {
    return CorruptMap(
        fmt::format("map update: block_count: {} blocks need at least {} bytes, {} left", count,
                    static_cast<std::size_t>(count) * kMapBlockHeaderSize, body));
  }
  v.entries.reserve(count);
  std::set<MapBlockKey> seen;
  std::size_t at = kMapUpdateHeaderSize;
  for (std::uint32_t i = 0; i < count; ++i) {
    if (payload.size() - at < kMapBlockHeaderSize) {
      return CorruptMap(
          fmt::format("map update: block {}: header at byte {} runs past the end", i, at));
    }
    const std::uint8_t* b = payload.data() + at;
    MapBlockEntry e;
    e.key = {static_cast<std::int32_t>(Load32(b)), static_cast<std::int32_t>(Load32(b + 4)),
             static_cast<std::int32_t>(Load32(b + 8))};
    const std::uint8_t op = b[12];
    if (op < 1 || op > 3) {
      return CorruptMap(
          fmt::format("map update: block {} {}: op: {} is not 1 (added), 2 (changed) "
                      "or 3 (removed)",
                      i, BlockKeyText(e.key), op));
    }
    e.op = static_cast<BlockOp>(op);
    if (b[13] != 0 || b[14] != 0 || b[15] != 0) {
      return CorruptMap(
          fmt::format("map update: block {} {}: reserved bytes are not 0", i, BlockKeyText(e.key)));
    }
    e.version = Load64(b + 16);
    const std::uint32_t size = Load32(b + 24);
    at += kMapBlockHeaderSize;
    if (size > payload.size() - at) {
      return CorruptMap(fmt::format("map update: block {} {}: geometry_size: {} bytes but {} left",
                                    i, BlockKeyText(e.key), size, payload.size() - at));
    }
    if (e.op == BlockOp::kRemoved && size != 0) {
      return CorruptMap(fmt::format("map update: block {} {}: removed, but geometry_size is {}", i,
                                    BlockKeyText(e.key), size));
    }
    if (e.op != BlockOp::kRemoved && size < kGeometryHeaderSize) {
      return CorruptMap(
          fmt::format("map update: block {} {}: {}, but geometry_size {} is below the "
                      "{}-byte geometry header",
                      i, BlockKeyText(e.key), BlockOpName(e.op), size, kGeometryHeaderSize));
    }
    if (!seen.insert(e.key).second) {
      return CorruptMap(
          fmt::format("map update: block {} {} is listed twice", i, BlockKeyText(e.key)));
    }
    e.geometry = payload.subspan(at, size);
    at += size;
    v.entries.push_back(e);
  }
  if (at != payload.size()) {
    return CorruptMap(fmt::format("map update: {} bytes after the last of {} blocks",
                                  payload.size() - at, count));
  }
  return v;
}

Status MapUpdateDecoder::Decode(std::span<const std::uint8_t> payload, DecodedMapUpdate& out,
                                const MapUpdateLimits& limits) {
  TELEMESH_ASSIGN_OR_RETURN(const MapUpdateView view, ParseMapUpdate(payload, limits));
  out.info = view.info;
  out.blocks.resize(view.entries.size());
  for (std::size_t i = 0; i < view.entries.size(); ++i) {
    const MapBlockEntry& e = view.entries[i];
    DecodedBlock& d = out.blocks[i];
    d.key = e.key;
    d.op = e.op;
    d.version = e.version;
    d.mesh.Clear();
    if (e.op == BlockOp::kRemoved) continue;
    if (auto st = geometry_.Decode(e.geometry, d.mesh, limits.geometry, /*allow_draco=*/false);
        !st) {
      return MakeError(st.error().code, fmt::format("map update: block {} {}: {}", i,
                                                    BlockKeyText(e.key), st.error().message));
    }
  }
  return {};
}

Status WriteScanState(const ScanState& s, std::vector<std::uint8_t>& out) {
  if (s.trajectory.size() % 3 != 0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("scan state: trajectory holds {} floats, not 3 per point",
                                 s.trajectory.size()));
  }
  for (float v : s.T_world_cam) {
    if (!std::isfinite(v)) {
      return MakeError(ErrorCode::kInvalidArgument, "scan state: T_world_cam is not finite");
    }
  }
  if (!s.jpeg.empty() && (s.jpeg.size() < 3 || s.jpeg[0] != 0xFF || s.jpeg[1] != 0xD8)) {
    return MakeError(ErrorCode::kInvalidArgument, "scan state: jpeg does not start with FF D8");
  }
  if (static_cast<int>(s.tracking) > 2) {
    return MakeError(ErrorCode::kInvalidArgument, "scan state: tracking is not 0-2");
  }
  const std::size_t points = s.trajectory.size() / 3;
  out.assign(kScanStateHeaderSize + s.trajectory.size() * 4 + s.jpeg.size(), 0);
  std::uint8_t* p = out.data();
  Store32(p, kScanStateMagic);
  p[4] = kMapUpdateVersion;
  p[5] = static_cast<std::uint8_t>(s.tracking);
  p[6] = static_cast<std::uint8_t>((s.paused ? kStatePaused : 0) | (s.fused ? kStateFused : 0));
  Store64(p + 8, s.frame_index);
  for (int i = 0; i < 16; ++i) StoreF32(p + 16 + 4 * i, s.T_world_cam[i]);
  StoreF32(p + 80, s.fx);
  StoreF32(p + 84, s.fy);
  StoreF32(p + 88, s.cx);
  StoreF32(p + 92, s.cy);
  Store16(p + 96, s.width);
  Store16(p + 98, s.height);
  Store32(p + 100, s.frames_fused);
  Store32(p + 104, s.frames_lost);
  Store32(p + 108, static_cast<std::uint32_t>(points));
  Store32(p + 112, static_cast<std::uint32_t>(s.jpeg.size()));
  p += kScanStateHeaderSize;
  for (float v : s.trajectory) {
    StoreF32(p, v);
    p += 4;
  }
  if (!s.jpeg.empty()) std::memcpy(p, s.jpeg.data(), s.jpeg.size());
  return {};
}

Status ParseScanState(std::span<const std::uint8_t> payload, ScanState& s,
                      const ScanStateLimits& limits) {
  if (payload.size() < kScanStateHeaderSize) {
    return CorruptMap(fmt::format("scan state: {} bytes is shorter than its {}-byte header",
                                  payload.size(), kScanStateHeaderSize));
  }
  const std::uint8_t* p = payload.data();
  if (Load32(p) != kScanStateMagic) {
    return CorruptMap(fmt::format("scan state: magic: 0x{:08X} is not 0x{:08X} (\"TMSS\")",
                                  Load32(p), kScanStateMagic));
  }
  if (p[4] != kMapUpdateVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("scan state: version: {} is not {}", p[4], kMapUpdateVersion));
  }
  if (p[5] > 2) {
    return CorruptMap(
        fmt::format("scan state: tracking: {} is not 0 (ok), 1 (lost) or 2 "
                    "(relocalised)",
                    p[5]));
  }
  if ((p[6] & ~(kStatePaused | kStateFused)) != 0 || p[7] != 0) {
    return CorruptMap(
        fmt::format("scan state: flags: 0x{:02X} has unknown bits", p[6] | p[7] << 8));
  }
  const std::uint32_t points = Load32(p + 108);
  const std::uint32_t jpeg = Load32(p + 112);
  if (points > limits.max_trajectory) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("scan state: trajectory_points: {} exceeds the limit of {}",
                                 points, limits.max_trajectory));
  }
  if (jpeg > limits.max_jpeg_bytes) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("scan state: jpeg_size: {} exceeds the limit of {}", jpeg,
                                 limits.max_jpeg_bytes));
  }
  const std::size_t want = kScanStateHeaderSize + std::size_t{points} * 12 + jpeg;
  if (want != payload.size()) {
    return CorruptMap(
        fmt::format("scan state: {} trajectory points and a {}-byte JPEG need {} bytes, "
                    "the payload has {}",
                    points, jpeg, want, payload.size()));
  }
  for (int i = 0; i < 16; ++i) {
    s.T_world_cam[i] = LoadF32(p + 16 + 4 * i);
    if (!std::isfinite(s.T_world_cam[i])) {
      return CorruptMap(fmt::format("scan state: T_world_cam[{}] is not finite", i));
    }
  }
  s.tracking = static_cast<TrackingState>(p[5]);
  s.paused = (p[6] & kStatePaused) != 0;
  s.fused = (p[6] & kStateFused) != 0;
  s.frame_index = Load64(p + 8);
  s.fx = LoadF32(p + 80);
  s.fy = LoadF32(p + 84);
  s.cx = LoadF32(p + 88);
  s.cy = LoadF32(p + 92);
  s.width = Load16(p + 96);
  s.height = Load16(p + 98);
  s.frames_fused = Load32(p + 100);
  s.frames_lost = Load32(p + 104);
  s.trajectory.resize(std::size_t{points} * 3);
  const std::uint8_t* t = p + kScanStateHeaderSize;
  for (std::size_t i = 0; i < s.trajectory.size(); ++i) s.trajectory[i] = LoadF32(t + 4 * i);
  const std::uint8_t* j = t + std::size_t{points} * 12;
  s.jpeg.assign(j, j + jpeg);
  if (jpeg > 0 && (jpeg < 3 || j[0] != 0xFF || j[1] != 0xD8)) {
    return CorruptMap("scan state: jpeg: does not start with the JPEG marker FF D8");
  }
  return {};
}

}  // namespace telemesh::codec
