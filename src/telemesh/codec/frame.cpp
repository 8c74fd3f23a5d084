// Frame payload layout (docs/codec.md, "Frame payload"), little-endian:
//   0 magic u32 · 4 version u8 · 5 appearance u8 · 6 flags u8 (bit 0 keyframe, always set; bit 1
//   uvs sent) · 7 reserved u8 (0) · 8 geometry_size u32 · 12 appearance_size u32 ·
//   16 geometry section · appearance section
// views appearance section:
//   0 texture_width u16 · 2 texture_height u16 · 4 region_count u16 · 6 reserved u16 (0) ·
//   8 regions, 16 bytes each: camera u8 · 3 reserved (0) · x u16 · y u16 · width u16 ·
//   height u16 · jpeg_size u32 · then the regions' JPEGs back to back, in region order
#include "telemesh/codec/frame.hpp"

#include <algorithm>
#include <cstring>

#include <fmt/format.h>

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

constexpr std::uint8_t kFrameKeyframe = 1u << 0;
constexpr std::uint8_t kFrameUvsSent = 1u << 1;
constexpr std::size_t kViewsHeaderSize = 8;
constexpr std::size_t kRegionSize = 16;
constexpr std::size_t kMaxRegions = 255;

Error CorruptFrame(std::string message) { return Error{ErrorCode::kCorrupt, std::move(message)}; }

}  // namespace

std::string_view AppearanceName(Appearance appearance) {
  switch (appearance) {
    case Appearance::kNone:
      return "none";
    case Appearance::kVertex:
      return "vertex";
    case Appearance::kViews:
      return "views";
  }
  return "unknown";
}

Expected<Appearance> ParseAppearance(std::string_view name) {
  for (Appearance a : {Appearance::kNone, Appearance::kVertex, Appearance::kViews}) {
    if (name == AppearanceName(a)) return a;
  }
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("appearance \"{}\" is not one of none, vertex, views", name));
}

Expected<FrameSizes> FrameEncoder::Encode(const TriangleMesh& mesh, ImageView<const Rgb8> texture,
                                          std::span<const TextureRegion> regions,
                                          const FrameConfig& config,
                                          std::vector<std::uint8_t>& out) {
  const bool views = config.appearance == Appearance::kViews;
  if (config.appearance != Appearance::kNone && config.appearance != Appearance::kVertex &&
      !views) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("frame appearance {} is not 0-2",
                                                              static_cast<int>(config.appearance)));
  }
  if (views) {
    if (config.jpeg_quality < 1 || config.jpeg_quality > 100) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("frame jpeg_quality {} is not in 1-100", config.jpeg_quality));
    }
    if (texture.width() > 0xFFFF || texture.height() > 0xFFFF) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("frame texture of {} x {} pixels exceeds 65535 per side",
                                   texture.width(), texture.height()));
    }
    if (regions.size() > kMaxRegions) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("frame has {} texture regions, at most {}", regions.size(), kMaxRegions));
    }
    for (std::size_t i = 0; i < regions.size(); ++i) {
      const TextureRegion& r = regions[i];
      if (r.width <= 0 || r.height <= 0 || r.x < 0 || r.y < 0 || r.x + r.width > texture.width() ||
          r.y + r.height > texture.height()) {
        return MakeError(
            ErrorCode::kInvalidArgument,
            fmt::format("frame region {} ({}, {}, {} x {}) is empty or outside the "
                        "{} x {} texture",
                        i, r.x, r.y, r.width, r.height, texture.width(), texture.height()));
      }
    }
  }
  GeometryConfig g = config.geometry;
  g.send_colors = config.appearance == Appearance::kVertex;
  g.send_source_camera = views;
  g.send_uvs = views && config.send_uvs;

  const std::size_t bound = GeometryEncodeBound(mesh.num_vertices(), mesh.num_triangles(), g);
  if (scratch_.size() < bound) scratch_.resize(bound);  // grows only: no refill per frame
  TELEMESH_ASSIGN_OR_RETURN(const std::size_t geometry_size, geometry_.Encode(mesh, g, scratch_));

  FrameSizes sizes;
  sizes.geometry = geometry_size;
  out.resize(kFrameHeaderSize);
  out.insert(out.end(), scratch_.begin(), scratch_.begin() + static_cast<long>(geometry_size));
  if (views) {
    const std::size_t table = kFrameHeaderSize + geometry_size;
    out.resize(table + kViewsHeaderSize + kRegionSize * regions.size());
    std::uint8_t* t = out.data() + table;
    Store16(t, static_cast<std::uint32_t>(texture.width()));
    Store16(t + 2, static_cast<std::uint32_t>(texture.height()));
    Store16(t + 4, static_cast<std::uint32_t>(regions.size()));
    Store16(t + 6, 0);
    for (std::size_t i = 0; i < regions.size(); ++i) {
      const TextureRegion& r = regions[i];
      TELEMESH_ASSIGN_OR_RETURN(
          const std::span<const std::uint8_t> jpeg,
          jpeg_.Encode(texture.Sub(r.x, r.y, r.width, r.height), config.jpeg_quality));
      out.insert(out.end(), jpeg.begin(), jpeg.end());
      std::uint8_t* e = out.data() + table + kViewsHeaderSize + kRegionSize * i;  // after insert
      e[0] = r.camera;
      e[1] = e[2] = e[3] = 0;
      Store16(e + 4, static_cast<std::uint32_t>(r.x));
      Store16(e + 6, static_cast<std::uint32_t>(r.y));
      Store16(e + 8, static_cast<std::uint32_t>(r.width));
      Store16(e + 10, static_cast<std::uint32_t>(r.height));
      Store32(e + 12, static_cast<std::uint32_t>(jpeg.size()));
    }
    sizes.appearance = out.size() - table;
  }
  std::uint8_t* h = out.data();
  Store32(h, kFrameMagic);
  h[4] = kFrameVersion;
  h[5] = static_cast<std::uint8_t>(config.appearance);
  h[6] = static_cast<std::uint8_t>(kFrameKeyframe |
                                   (g.send_uvs && !mesh.uvs.empty() ? kFrameUvsSent : 0));
  h[7] = 0;
  Store32(h + 8, static_cast<std::uint32_t>(sizes.geometry));
  Store32(h + 12, static_cast<std::uint32_t>(sizes.appearance));
  return sizes;
}

Status FrameDecoder::Decode(std::span<const std::uint8_t> payload, DecodedFrame& out,
                            const FrameLimits& limits, bool allow_draco) {
  if (payload.size() < kFrameHeaderSize) {
    return Unexpected(CorruptFrame(
        fmt::format("frame header: {} bytes, {} needed", payload.size(), kFrameHeaderSize)));
  }
  const std::uint8_t* h = payload.data();
  if (Load32(h) != kFrameMagic) {
    return Unexpected(CorruptFrame(
        fmt::format("frame header: magic 0x{:08x} is not 0x{:08x}", Load32(h), kFrameMagic)));
  }
  if (h[4] != kFrameVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("frame header: version {} is not {}", h[4], kFrameVersion));
  }
  if (h[5] > 2) {
    return Unexpected(CorruptFrame(fmt::format("frame header: appearance {} is not 0-2", h[5])));
  }
  if ((h[6] & ~(kFrameKeyframe | kFrameUvsSent)) != 0 || !(h[6] & kFrameKeyframe)) {
    return Unexpected(
        CorruptFrame(fmt::format("frame header: flags 0x{:02x} are not a keyframe's", h[6])));
  }
  if (h[7] != 0) {
    return Unexpected(CorruptFrame(fmt::format("frame header: reserved {} is not 0", h[7])));
  }
  const std::uint32_t gsize = Load32(h + 8), asize = Load32(h + 12);
  const std::size_t left = payload.size() - kFrameHeaderSize;
  if (gsize > left || asize != left - gsize) {
    return Unexpected(
        CorruptFrame(fmt::format("frame header: geometry_size {} + appearance_size {} "
                                 "is not the {} bytes after the header",
                                 gsize, asize, left)));
  }
  out.appearance = static_cast<Appearance>(h[5]);
  out.uvs_sent = h[6] & kFrameUvsSent;
  out.sizes = {gsize, asize};
  const auto geometry = payload.subspan(kFrameHeaderSize, gsize);
  const auto appearance = payload.subspan(kFrameHeaderSize + gsize);
  TELEMESH_ASSIGN_OR_RETURN(const GeometryInfo info,
                            ParseGeometryHeader(geometry, limits.geometry));
  out.backend = info.backend;
  if (info.uvs != out.uvs_sent) {
    return Unexpected(CorruptFrame("frame header: the uvs-sent flag differs from the geometry's"));
  }
  TELEMESH_RETURN_IF_ERROR(geometry_.Decode(geometry, out.mesh, limits.geometry, allow_draco));

  out.regions.clear();
  if (out.appearance != Appearance::kViews) {
    if (asize != 0) {
      return Unexpected(CorruptFrame(fmt::format("frame appearance {}: appearance_size {} is not 0",
                                                 AppearanceName(out.appearance), asize)));
    }
    out.texture.Resize(0, 0);
    return {};
  }
  if (appearance.size() < kViewsHeaderSize) {
    return Unexpected(CorruptFrame(fmt::format("frame views section: {} bytes, {} needed",
                                               appearance.size(), kViewsHeaderSize)));
  }
  const std::uint8_t* v = appearance.data();
  const int tw = Load16(v), th = Load16(v + 2);
  const std::size_t count = Load16(v + 4);
  if (std::int64_t{tw} * th > limits.max_texture_pixels) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("frame views section: texture of {} x {} pixels exceeds the "
                                 "limit of {}",
                                 tw, th, limits.max_texture_pixels));
  }
  if (Load16(v + 6) != 0) {
    return Unexpected(
        CorruptFrame(fmt::format("frame views section: reserved {} is not 0", Load16(v + 6))));
  }
  if (count > kMaxRegions || count * kRegionSize > appearance.size() - kViewsHeaderSize) {
    return Unexpected(
        CorruptFrame(fmt::format("frame views section: region_count {} does not fit the "
                                 "{} bytes",
                                 count, appearance.size())));
  }
  // Check the whole table before touching the texture, so a bad table allocates nothing.
  std::size_t jpeg_total = 0;
  const std::size_t data_at = kViewsHeaderSize + kRegionSize * count;
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint8_t* e = v + kViewsHeaderSize + kRegionSize * i;
    const TextureRegion r{e[0], Load16(e + 4), Load16(e + 6), Load16(e + 8), Load16(e + 10)};
    if (e[1] != 0 || e[2] != 0 || e[3] != 0) {
      return Unexpected(
          CorruptFrame(fmt::format("frame views region {}: reserved bytes are not 0", i)));
    }
    if (r.width == 0 || r.height == 0 || r.x + r.width > tw || r.y + r.height > th) {
      return Unexpected(
          CorruptFrame(fmt::format("frame views region {}: ({}, {}, {} x {}) is empty or "
                                   "outside the {} x {} texture",
                                   i, r.x, r.y, r.width, r.height, tw, th)));
    }
    const std::uint32_t js = Load32(e + 12);
    if (js > appearance.size() - data_at - jpeg_total) {
      return Unexpected(
          CorruptFrame(fmt::format("frame views region {}: jpeg_size {} exceeds the {} "
                                   "bytes left",
                                   i, js, appearance.size() - data_at - jpeg_total)));
    }
    jpeg_total += js;
    out.regions.push_back(r);
  }
  if (data_at + jpeg_total != appearance.size()) {
    return Unexpected(CorruptFrame(fmt::format("frame views section: {} trailing bytes",
                                               appearance.size() - data_at - jpeg_total)));
  }
  out.texture.Resize(tw, th);
  out.texture.Fill(Rgb8{});
  std::size_t at = data_at;
  for (std::size_t i = 0; i < count; ++i) {
    const TextureRegion& r = out.regions[i];
    const std::uint32_t js = Load32(v + kViewsHeaderSize + kRegionSize * i + 12);
    if (auto ok = io::DecodeJpegInto(appearance.subspan(at, js),
                                     out.texture.view().Sub(r.x, r.y, r.width, r.height));
        !ok) {
      return Unexpected(ok.error().WithContext(fmt::format("frame views region {}", i)));
    }
    at += js;
  }
  return {};
}

}  // namespace telemesh::codec
