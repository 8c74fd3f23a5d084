// Geometry section layout (docs/codec.md, "Geometry section"), little-endian:
//   0 backend u8 · 1 version u8 · 2 attributes u8 (bit 0 colours, 1 source camera, 2 uvs,
//   3 zstd body) · 3 position_bits u8 · 4 color_bits u8 · 5 uv_bits u8 · 6 reserved u16 (0) ·
//   8 num_vertices u32 · 12 num_triangles u32 · 16 origin f32[3] · 28 extent f32[3] · 40 body
// meshopt body: streams, each `size u32, bytes`: positions (u16 x, y, z, 0), attributes if colours
// or cameras (u8 r, g, b, camera), uvs (u16 u, v), indices (meshopt index codec); with the zstd bit
// the body is `raw_size u32` and one zstd frame of those streams.
// raw body: `raw_size u32` and the LZF/zlib-compressed bytes of f32 positions, rgb8 colours, u8
// cameras, f32 uvs, u32 indices (seed 000 / seed 003 baselines); LZF stores the bytes as they are
// when they do not shrink (compressed size == raw_size).
#include "telemesh/codec/mesh_codec.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <liblzf/lzf.h>
#include <meshoptimizer.h>
#include <zlib.h>
#include <zstd.h>

#ifdef TELEMESH_HAVE_DRACO
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#endif

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

constexpr std::uint8_t kGeometryVersion = 1;
constexpr std::uint8_t kHasColors = 1u << 0;
constexpr std::uint8_t kHasCamera = 1u << 1;
constexpr std::uint8_t kHasUvs = 1u << 2;
constexpr std::uint8_t kZstdBody = 1u << 3;
constexpr std::uint8_t kKnownAttributes = kHasColors | kHasCamera | kHasUvs | kZstdBody;

constexpr std::size_t kPositionStride = 8;   // u16 x, y, z, 0
constexpr std::size_t kAttributeStride = 4;  // u8 r, g, b, camera
constexpr std::size_t kUvStride = 4;         // u16 u, v

std::uint32_t Levels(int bits) { return (1u << bits) - 1u; }

// Uniform scalar quantization in the bounding box: q = round((p - origin) / step) with
// step = extent / (2^bits - 1), so |p - dequantized| <= step / 2 per axis.
std::uint16_t QuantizeUnit(float t, std::uint32_t levels) {
  const float q = std::nearbyint(std::clamp(t, 0.0f, 1.0f) * static_cast<float>(levels));
  return static_cast<std::uint16_t>(q);
}
float Dequantize(std::uint32_t q, std::uint32_t levels) {
  return static_cast<float>(q) / static_cast<float>(levels);
}
// Colour channel to `bits` and back: the nearest of 2^bits evenly spaced levels over 0..255.
std::uint8_t QuantizeColor(std::uint8_t v, std::uint32_t levels) {
  return static_cast<std::uint8_t>((v * levels + 127u) / 255u);
}
std::uint8_t DequantizeColor(std::uint8_t q, std::uint32_t levels) {
  return static_cast<std::uint8_t>((q * 255u + levels / 2u) / levels);
}

struct Layout {
  std::size_t nv = 0, nt = 0;
  bool colors = false, camera = false, uvs = false;
  // Raw layout byte counts.
  std::size_t RawSize() const {
    return nv * 12 + (colors ? nv * 3 : 0) + (camera ? nv : 0) + (uvs ? nv * 8 : 0) + nt * 12;
  }
  // Upper bound of the meshopt streams with their size prefixes.
  std::size_t MeshoptStreamsBound() const {
    std::size_t s = 4 + meshopt_encodeVertexBufferBound(nv, kPositionStride);
    if (colors || camera) s += 4 + meshopt_encodeVertexBufferBound(nv, kAttributeStride);
    if (uvs) s += 4 + meshopt_encodeVertexBufferBound(nv, kUvStride);
    s += 4 + meshopt_encodeIndexBufferBound(nt * 3, nv);
    return s;
  }
};

Error Corrupt(std::string message) { return Error{ErrorCode::kCorrupt, std::move(message)}; }

Status CheckConfig(const GeometryConfig& c) {
  if (c.position_bits < 1 || c.position_bits > 16) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("geometry position_bits {} is not in 1-16", c.position_bits));
  }
  if (c.color_bits < 1 || c.color_bits > 8) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("geometry color_bits {} is not in 1-8", c.color_bits));
  }
  if (c.uv_bits < 1 || c.uv_bits > 16) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("geometry uv_bits {} is not in 1-16", c.uv_bits));
  }
  if (c.zstd_level < 0 || c.zstd_level > 19) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("geometry zstd_level {} is not in 0-19", c.zstd_level));
  }
  return {};
}

void WriteHeader(std::uint8_t* h, GeometryBackend backend, std::uint8_t attributes,
                 const GeometryConfig& c, bool quantized, const Layout& l, const Aabb& box) {
  h[0] = static_cast<std::uint8_t>(backend);
  h[1] = kGeometryVersion;
  h[2] = attributes;
  h[3] = quantized ? static_cast<std::uint8_t>(c.position_bits) : 0;
  h[4] = quantized && l.colors ? static_cast<std::uint8_t>(c.color_bits) : 8;
  h[5] = quantized && l.uvs ? static_cast<std::uint8_t>(c.uv_bits) : 0;
  Store16(h + 6, 0);
  Store32(h + 8, static_cast<std::uint32_t>(l.nv));
  Store32(h + 12, static_cast<std::uint32_t>(l.nt));
  const Eigen::Vector3f origin = box.Empty() ? Eigen::Vector3f::Zero() : box.min;
  const Eigen::Vector3f extent = box.Size();
  for (int a = 0; a < 3; ++a) {
    StoreF32(h + 16 + 4 * a, origin[a]);
    StoreF32(h + 28 + 4 * a, extent[a]);
  }
}

// Reads `size u32, bytes` from [at, end); advances `at`.
Expected<std::span<const std::uint8_t>> ReadStream(std::span<const std::uint8_t> body,
                                                   std::size_t& at, std::string_view name) {
  if (body.size() - at < 4) {
    return Unexpected(Corrupt(fmt::format("geometry {} stream: size field truncated", name)));
  }
  const std::uint32_t size = Load32(body.data() + at);
  at += 4;
  if (size > body.size() - at) {
    return Unexpected(Corrupt(fmt::format("geometry {} stream: size {} exceeds the {} bytes left",
                                          name, size, body.size() - at)));
  }
  const auto s = body.subspan(at, size);
  at += size;
  return s;
}

#ifdef TELEMESH_HAVE_DRACO
Expected<std::size_t> EncodeDraco(const TriangleMesh& mesh, const GeometryConfig& c,
                                  const Layout& l, std::span<std::uint8_t> body) {
  draco::Mesh dm;
  dm.set_num_points(static_cast<std::uint32_t>(l.nv));
  dm.SetNumFaces(l.nt);
  for (std::size_t t = 0; t < l.nt; ++t) {
    draco::Mesh::Face f;
    for (int k = 0; k < 3; ++k) f[k] = draco::PointIndex(mesh.triangles[t][k]);
    dm.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(t)), f);
  }
  auto add = [&](draco::GeometryAttribute::Type type, int comps, draco::DataType dt,
                 bool normalized, const void* data, std::size_t stride) {
    draco::GeometryAttribute ga;
    ga.Init(type, nullptr, static_cast<std::int8_t>(comps), dt, normalized,
            static_cast<std::int64_t>(stride), 0);
    const int id = dm.AddAttribute(ga, true, static_cast<std::uint32_t>(l.nv));
    draco::PointAttribute* pa = dm.attribute(id);
    const auto* bytes = static_cast<const std::uint8_t*>(data);
    for (std::size_t v = 0; v < l.nv; ++v) {
      pa->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(v)),
                            bytes + v * stride);
    }
  };
  add(draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32, false, mesh.positions.data(),
      sizeof(Eigen::Vector3f));
  if (l.colors)
    add(draco::GeometryAttribute::COLOR, 3, draco::DT_UINT8, true, mesh.colors.data(), 3);
  if (l.camera) {
    add(draco::GeometryAttribute::GENERIC, 1, draco::DT_UINT8, false, mesh.source_camera.data(), 1);
  }
  if (l.uvs) {
    add(draco::GeometryAttribute::TEX_COORD, 2, draco::DT_FLOAT32, false, mesh.uvs.data(),
        sizeof(Eigen::Vector2f));
  }
  draco::Encoder enc;
  enc.SetAttributeQuantization(draco::GeometryAttribute::POSITION, c.position_bits);
  if (l.uvs) enc.SetAttributeQuantization(draco::GeometryAttribute::TEX_COORD, c.uv_bits);
  if (l.colors) enc.SetAttributeQuantization(draco::GeometryAttribute::COLOR, c.color_bits);
  enc.SetSpeedOptions(5, 5);
  draco::EncoderBuffer buf;
  const draco::Status st = enc.EncodeMeshToBuffer(dm, &buf);
  if (!st.ok()) {
    return MakeError(ErrorCode::kInternal,
                     fmt::format("draco encoding failed: {}", st.error_msg_string()));
  }
  if (buf.size() > body.size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("draco output of {} bytes exceeds the {} bytes given", buf.size(),
                                 body.size()));
  }
  std::memcpy(body.data(), buf.data(), buf.size());
  return buf.size();
}

Status DecodeDraco(std::span<const std::uint8_t> body, const GeometryInfo& info,
                   const GeometryLimits& limits, TriangleMesh& mesh) {
  draco::DecoderBuffer buf;
  buf.Init(reinterpret_cast<const char*>(body.data()), body.size());
  draco::Decoder dec;
  auto result = dec.DecodeMeshFromBuffer(&buf);
  if (!result.ok()) {
    return Unexpected(
        Corrupt(fmt::format("geometry draco body: {}", result.status().error_msg_string())));
  }
  const std::unique_ptr<draco::Mesh> dm = std::move(result).value();
  const std::size_t nv = dm->num_points(), nt = dm->num_faces();
  if (nv > limits.max_vertices || nt > limits.max_triangles) {
    return Unexpected(
        Corrupt(fmt::format("geometry draco body: {} vertices, {} triangles exceed "
                            "the limits",
                            nv, nt)));
  }
  const draco::PointAttribute* pos = dm->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (pos == nullptr || pos->num_components() != 3) {
    return Unexpected(Corrupt("geometry draco body: no 3-component position attribute"));
  }
  const draco::PointAttribute* col = dm->GetNamedAttribute(draco::GeometryAttribute::COLOR);
  const draco::PointAttribute* cam = dm->GetNamedAttribute(draco::GeometryAttribute::GENERIC);
  const draco::PointAttribute* uv = dm->GetNamedAttribute(draco::GeometryAttribute::TEX_COORD);
  if (info.colors != (col != nullptr) || info.source_camera != (cam != nullptr) ||
      info.uvs != (uv != nullptr)) {
    return Unexpected(Corrupt("geometry draco body: attributes differ from the header's"));
  }
  mesh.positions.resize(nv);
  mesh.colors.resize(col ? nv : 0);
  mesh.source_camera.resize(cam ? nv : 0);
  mesh.uvs.resize(uv ? nv : 0);
  for (std::uint32_t v = 0; v < nv; ++v) {
    const draco::PointIndex p(v);
    pos->ConvertValue<float, 3>(pos->mapped_index(p), mesh.positions[v].data());
    if (col) {
      std::uint8_t c[3] = {};
      col->ConvertValue<std::uint8_t, 3>(col->mapped_index(p), c);
      mesh.colors[v] = {c[0], c[1], c[2]};
    }
    if (cam) cam->ConvertValue<std::uint8_t, 1>(cam->mapped_index(p), &mesh.source_camera[v]);
    if (uv) uv->ConvertValue<float, 2>(uv->mapped_index(p), mesh.uvs[v].data());
  }
  mesh.triangles.resize(nt);
  for (std::uint32_t t = 0; t < nt; ++t) {
    const draco::Mesh::Face& f = dm->face(draco::FaceIndex(t));
    for (int k = 0; k < 3; ++k) {
      if (f[k].value() >= nv) {
        return Unexpected(
            Corrupt(fmt::format("geometry draco body: triangle {} index {} is not "
                                "below the {} vertices",
                                t, f[k].value(), nv)));
      }
      mesh.triangles[t][k] = f[k].value();
    }
  }
  return {};
}
#endif

}  // namespace

std::string_view GeometryBackendName(GeometryBackend backend) {
  switch (backend) {
    case GeometryBackend::kMeshopt:
      return "meshopt";
    case GeometryBackend::kDraco:
      return "draco";
    case GeometryBackend::kRawLzf:
      return "raw+lzf";
    case GeometryBackend::kRawZlib:
      return "raw+zlib";
  }
  return "unknown";
}

Expected<GeometryBackend> ParseGeometryBackend(std::string_view name) {
  for (GeometryBackend b : {GeometryBackend::kMeshopt, GeometryBackend::kDraco,
                            GeometryBackend::kRawLzf, GeometryBackend::kRawZlib}) {
    if (name == GeometryBackendName(b)) return b;
  }
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("geometry backend \"{}\" is not one of meshopt, draco, raw+lzf, "
                               "raw+zlib",
                               name));
}

bool GeometryBackendAvailable(GeometryBackend backend) {
#ifdef TELEMESH_HAVE_DRACO
  return backend >= GeometryBackend::kMeshopt && backend <= GeometryBackend::kRawZlib;
#else
  return backend == GeometryBackend::kMeshopt || backend == GeometryBackend::kRawLzf ||
         backend == GeometryBackend::kRawZlib;
#endif
}

std::size_t GeometryEncodeBound(std::size_t num_vertices, std::size_t num_triangles,
                                const GeometryConfig& config) {
  const Layout l{num_vertices, num_triangles, true, true, true};
  std::size_t body = 0;
  switch (config.backend) {
    case GeometryBackend::kMeshopt:
      body = 4 + ZSTD_compressBound(l.MeshoptStreamsBound());
      break;
    case GeometryBackend::kRawLzf:
    case GeometryBackend::kRawZlib:
      body = 4 + compressBound(static_cast<uLong>(l.RawSize())) + l.RawSize();
      break;
    case GeometryBackend::kDraco:
      // Draco's output is far below the raw floats; allow the raw layout twice over.
      body = 2 * l.RawSize() + 1024;
      break;
  }
  return kGeometryHeaderSize + body;
}

Expected<std::size_t> GeometryEncoder::Encode(const TriangleMesh& mesh,
                                              const GeometryConfig& config,
                                              std::span<std::uint8_t> out) {
  TELEMESH_RETURN_IF_ERROR(CheckConfig(config));
  if (!GeometryBackendAvailable(config.backend)) {
    return MakeError(ErrorCode::kUnsupported, fmt::format("geometry backend {} is not built in",
                                                          GeometryBackendName(config.backend)));
  }
  if (auto ok = mesh.Validate(); !ok) {
    return Unexpected(ok.error().WithContext("geometry encoder: mesh"));
  }
  Layout l;
  l.nv = mesh.num_vertices();
  l.nt = mesh.num_triangles();
  if (l.nv > 0xFFFF'FFFFu || l.nt > 0xFFFF'FFFFu) {
    return MakeError(ErrorCode::kInvalidArgument, "geometry encoder: counts exceed 2^32");
  }
  l.colors = config.send_colors && !mesh.colors.empty();
  l.camera = config.send_source_camera && !mesh.source_camera.empty();
  l.uvs = config.send_uvs && !mesh.uvs.empty();
  const std::size_t bound = GeometryEncodeBound(l.nv, l.nt, config);
  if (out.size() < bound) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("geometry encoder: output of {} bytes is below the bound of {}",
                                 out.size(), bound));
  }
  std::uint8_t attributes = static_cast<std::uint8_t>(
      (l.colors ? kHasColors : 0) | (l.camera ? kHasCamera : 0) | (l.uvs ? kHasUvs : 0));
  const Aabb box = mesh.Bounds();
  std::uint8_t* const header = out.data();
  const std::span<std::uint8_t> body = out.subspan(kGeometryHeaderSize);

  if (config.backend == GeometryBackend::kRawLzf || config.backend == GeometryBackend::kRawZlib) {
    // Seed 000 / seed 003 baselines: the attributes as they are, one compressed blob.
    remap_.resize(l.nv);
    for (std::size_t v = 0; v < l.nv; ++v) remap_[v] = static_cast<std::uint32_t>(v);
    const std::size_t raw = l.RawSize();
    packed_.resize(raw);
    std::uint8_t* p = packed_.data();
    for (const Eigen::Vector3f& x : mesh.positions) {
      for (int a = 0; a < 3; ++a, p += 4) StoreF32(p, x[a]);
    }
    if (l.colors) {
      std::memcpy(p, mesh.colors.data(), l.nv * 3);
      p += l.nv * 3;
    }
    if (l.camera) {
      std::memcpy(p, mesh.source_camera.data(), l.nv);
      p += l.nv;
    }
    if (l.uvs) {
      for (const Eigen::Vector2f& u : mesh.uvs) {
        for (int a = 0; a < 2; ++a, p += 4) StoreF32(p, u[a]);
      }
    }
    for (const Triangle& t : mesh.triangles) {
      for (int k = 0; k < 3; ++k, p += 4) Store32(p, t[k]);
    }
    Store32(body.data(), static_cast<std::uint32_t>(raw));
    std::size_t size = 0;
    if (config.backend == GeometryBackend::kRawLzf) {
      const unsigned int c = raw > 1
                                 ? lzf_compress(packed_.data(), static_cast<unsigned int>(raw),
                                                body.data() + 4, static_cast<unsigned int>(raw - 1))
                                 : 0;
      if (c == 0) {  // did not shrink: stored as it is
        if (raw > 0) std::memcpy(body.data() + 4, packed_.data(), raw);
        size = raw;
      } else {
        size = c;
      }
    } else {
      uLongf dest = static_cast<uLongf>(body.size() - 4);
      if (compress2(body.data() + 4, &dest, packed_.data(), static_cast<uLong>(raw), 6) != Z_OK) {
        return MakeError(ErrorCode::kInternal, "geometry encoder: zlib compression failed");
      }
      size = dest;
    }
    WriteHeader(header, config.backend, attributes, config, false, l, box);
    return kGeometryHeaderSize + 4 + size;
  }

  if (config.backend == GeometryBackend::kDraco) {
#ifdef TELEMESH_HAVE_DRACO
    remap_.clear();
    WriteHeader(header, config.backend, attributes, config, true, l, box);
    TELEMESH_ASSIGN_OR_RETURN(const std::size_t size, EncodeDraco(mesh, config, l, body));
    return kGeometryHeaderSize + size;
#endif
  }

  // meshopt: vertex cache order for the triangles, then vertices in first-use order.
  indices_.resize(l.nt * 3);
  remap_.resize(l.nv);
  const auto* tri = reinterpret_cast<const std::uint32_t*>(mesh.triangles.data());
  std::size_t used = l.nv;
  if (config.reorder && l.nt > 0) {
    // The FIFO-cache variant (linear time): on the studio's 5 mm frame 16 ms against 46 ms for
    // meshopt_optimizeVertexCache, for 5 % more bytes (docs/codec.md).
    meshopt_optimizeVertexCacheFifo(indices_.data(), tri, l.nt * 3, l.nv, 16);
    used = meshopt_optimizeVertexFetchRemap(remap_.data(), indices_.data(), l.nt * 3, l.nv);
    for (std::uint32_t& i : indices_) i = remap_[i];
  } else {
    std::copy(tri, tri + l.nt * 3, indices_.begin());
    for (std::size_t v = 0; v < l.nv; ++v) remap_[v] = static_cast<std::uint32_t>(v);
  }
  l.nv = used;

  const std::uint32_t plevels = Levels(config.position_bits);
  const Eigen::Vector3f origin = box.Empty() ? Eigen::Vector3f::Zero() : box.min;
  const Eigen::Vector3f extent = box.Size();
  Eigen::Vector3f inv;
  for (int a = 0; a < 3; ++a) inv[a] = extent[a] > 0 ? 1.0f / extent[a] : 0.0f;
  const bool zstd = config.zstd_level > 0;
  if (zstd) attributes |= kZstdBody;
  // Streams go straight to the output, or to packed_ for zstd to compress from.
  std::span<std::uint8_t> dst = body;
  if (zstd) {
    packed_.resize(l.MeshoptStreamsBound());
    dst = packed_;
  }
  std::size_t at = 0;
  auto put_stream = [&](const std::uint8_t* data, std::size_t stride) {
    const std::size_t n =
        meshopt_encodeVertexBuffer(dst.data() + at + 4, dst.size() - at - 4, data, l.nv, stride);
    Store32(dst.data() + at, static_cast<std::uint32_t>(n));
    at += 4 + n;
    return n;
  };
  const std::size_t n_in = mesh.num_vertices();
  stream_.resize(l.nv * kPositionStride);
  for (std::size_t v = 0; v < n_in; ++v) {
    const std::uint32_t to = remap_[v];
    if (to == ~0u) continue;
    std::uint8_t* q = stream_.data() + std::size_t{to} * kPositionStride;
    const Eigen::Vector3f t = (mesh.positions[v] - origin).cwiseProduct(inv);
    for (int a = 0; a < 3; ++a) Store16(q + 2 * a, QuantizeUnit(t[a], plevels));
    Store16(q + 6, 0);
  }
  if (put_stream(stream_.data(), kPositionStride) == 0) {
    return MakeError(ErrorCode::kInternal, "geometry encoder: position stream did not fit");
  }
  if (l.colors || l.camera) {
    const std::uint32_t clevels = Levels(config.color_bits);
    stream_.resize(l.nv * kAttributeStride);
    for (std::size_t v = 0; v < n_in; ++v) {
      const std::uint32_t to = remap_[v];
      if (to == ~0u) continue;
      std::uint8_t* q = stream_.data() + std::size_t{to} * kAttributeStride;
      const Rgb8 c = l.colors ? mesh.colors[v] : Rgb8{};
      q[0] = QuantizeColor(c.r, clevels);
      q[1] = QuantizeColor(c.g, clevels);
      q[2] = QuantizeColor(c.b, clevels);
      q[3] = l.camera ? mesh.source_camera[v] : 0;
    }
    if (put_stream(stream_.data(), kAttributeStride) == 0) {
      return MakeError(ErrorCode::kInternal, "geometry encoder: attribute stream did not fit");
    }
  }
  if (l.uvs) {
    const std::uint32_t ulevels = Levels(config.uv_bits);
    stream_.resize(l.nv * kUvStride);
    for (std::size_t v = 0; v < n_in; ++v) {
      const std::uint32_t to = remap_[v];
      if (to == ~0u) continue;
      std::uint8_t* q = stream_.data() + std::size_t{to} * kUvStride;
      Store16(q, QuantizeUnit(mesh.uvs[v].x(), ulevels));
      Store16(q + 2, QuantizeUnit(mesh.uvs[v].y(), ulevels));
    }
    if (put_stream(stream_.data(), kUvStride) == 0) {
      return MakeError(ErrorCode::kInternal, "geometry encoder: uv stream did not fit");
    }
  }
  const std::size_t ni = meshopt_encodeIndexBuffer(dst.data() + at + 4, dst.size() - at - 4,
                                                   indices_.data(), indices_.size());
  if (ni == 0) return MakeError(ErrorCode::kInternal, "geometry encoder: index stream did not fit");
  Store32(dst.data() + at, static_cast<std::uint32_t>(ni));
  at += 4 + ni;

  std::size_t body_size = at;
  if (zstd) {
    Store32(body.data(), static_cast<std::uint32_t>(at));
    const std::size_t z =
        ZSTD_compress(body.data() + 4, body.size() - 4, packed_.data(), at, config.zstd_level);
    if (ZSTD_isError(z)) {
      return MakeError(ErrorCode::kInternal,
                       fmt::format("geometry encoder: zstd: {}", ZSTD_getErrorName(z)));
    }
    body_size = 4 + z;
  }
  WriteHeader(header, config.backend, attributes, config, true, l, box);
  return kGeometryHeaderSize + body_size;
}

Expected<GeometryInfo> ParseGeometryHeader(std::span<const std::uint8_t> bytes,
                                           const GeometryLimits& limits) {
  if (bytes.size() < kGeometryHeaderSize) {
    return Unexpected(Corrupt(
        fmt::format("geometry header: {} bytes, {} needed", bytes.size(), kGeometryHeaderSize)));
  }
  const std::uint8_t* h = bytes.data();
  GeometryInfo info;
  if (h[0] < 1 || h[0] > 4) {
    return Unexpected(Corrupt(fmt::format("geometry header: backend {} is not 1-4", h[0])));
  }
  info.backend = static_cast<GeometryBackend>(h[0]);
  if (h[1] != kGeometryVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("geometry header: version {} is not {}", h[1], kGeometryVersion));
  }
  if ((h[2] & ~kKnownAttributes) != 0) {
    return Unexpected(
        Corrupt(fmt::format("geometry header: attributes 0x{:02x} has unknown bits", h[2])));
  }
  const bool raw =
      info.backend == GeometryBackend::kRawLzf || info.backend == GeometryBackend::kRawZlib;
  if ((h[2] & kZstdBody) && info.backend != GeometryBackend::kMeshopt) {
    return Unexpected(
        Corrupt("geometry header: zstd body bit set for a backend other than meshopt"));
  }
  info.colors = h[2] & kHasColors;
  info.source_camera = h[2] & kHasCamera;
  info.uvs = h[2] & kHasUvs;
  info.position_bits = h[3];
  info.color_bits = h[4];
  info.uv_bits = h[5];
  if (raw ? info.position_bits != 0 : (info.position_bits < 1 || info.position_bits > 16)) {
    return Unexpected(Corrupt(fmt::format("geometry header: position_bits {} is not {}",
                                          info.position_bits, raw ? "0" : "in 1-16")));
  }
  if (info.color_bits < 1 || info.color_bits > 8 || (raw && info.color_bits != 8)) {
    return Unexpected(
        Corrupt(fmt::format("geometry header: color_bits {} is not in 1-8", info.color_bits)));
  }
  if (raw || !info.uvs ? info.uv_bits != 0 : (info.uv_bits < 1 || info.uv_bits > 16)) {
    return Unexpected(Corrupt(
        fmt::format("geometry header: uv_bits {} does not fit the uv attribute", info.uv_bits)));
  }
  if (Load16(h + 6) != 0) {
    return Unexpected(Corrupt(fmt::format("geometry header: reserved {} is not 0", Load16(h + 6))));
  }
  info.num_vertices = Load32(h + 8);
  info.num_triangles = Load32(h + 12);
  if (info.num_vertices > limits.max_vertices) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("geometry header: num_vertices {} exceeds the limit of {}",
                                 info.num_vertices, limits.max_vertices));
  }
  if (info.num_triangles > limits.max_triangles) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("geometry header: num_triangles {} exceeds the limit of {}",
                                 info.num_triangles, limits.max_triangles));
  }
  if (info.num_triangles > 0 && info.num_vertices == 0) {
    return Unexpected(Corrupt(
        fmt::format("geometry header: num_triangles {} with no vertices", info.num_triangles)));
  }
  for (int a = 0; a < 3; ++a) {
    info.origin[a] = LoadF32(h + 16 + 4 * a);
    info.extent[a] = LoadF32(h + 28 + 4 * a);
    if (!std::isfinite(info.origin[a]) || !std::isfinite(info.extent[a]) || info.extent[a] < 0) {
      return Unexpected(
          Corrupt(fmt::format("geometry header: origin {} / extent {} on axis {} is "
                              "not a finite box",
                              info.origin[a], info.extent[a], a)));
    }
  }
  return info;
}

Status GeometryDecoder::Decode(std::span<const std::uint8_t> bytes, TriangleMesh& mesh,
                               const GeometryLimits& limits, bool allow_draco) {
  TELEMESH_ASSIGN_OR_RETURN(const GeometryInfo info, ParseGeometryHeader(bytes, limits));
  const std::span<const std::uint8_t> body = bytes.subspan(kGeometryHeaderSize);
  Layout l{info.num_vertices, info.num_triangles, info.colors, info.source_camera, info.uvs};
  mesh.normals.clear();

  if (info.backend == GeometryBackend::kDraco) {
    if (!allow_draco) {
      return MakeError(ErrorCode::kUnsupported,
                       "geometry backend draco is not decoded here (not hardened against "
                       "untrusted input)");
    }
#ifdef TELEMESH_HAVE_DRACO
    TELEMESH_RETURN_IF_ERROR(DecodeDraco(body, info, limits, mesh));
    return {};
#else
    return MakeError(ErrorCode::kUnsupported, "geometry backend draco is not built in");
#endif
  }

  mesh.positions.resize(l.nv);
  mesh.colors.resize(l.colors ? l.nv : 0);
  mesh.source_camera.resize(l.camera ? l.nv : 0);
  mesh.uvs.resize(l.uvs ? l.nv : 0);
  mesh.triangles.resize(l.nt);

  if (info.backend == GeometryBackend::kRawLzf || info.backend == GeometryBackend::kRawZlib) {
    if (body.size() < 4) return Unexpected(Corrupt("geometry raw body: raw_size truncated"));
    const std::uint32_t raw = Load32(body.data());
    if (raw != l.RawSize()) {
      return Unexpected(
          Corrupt(fmt::format("geometry raw body: raw_size {} is not the {} bytes "
                              "of the header's counts",
                              raw, l.RawSize())));
    }
    const auto packed = body.subspan(4);
    unpacked_.resize(raw);
    if (info.backend == GeometryBackend::kRawLzf) {
      if (packed.size() == raw) {
        if (raw > 0) std::memcpy(unpacked_.data(), packed.data(), raw);
      } else if (packed.size() > raw) {
        return Unexpected(Corrupt(
            fmt::format("geometry lzf body: {} bytes exceed raw_size {}", packed.size(), raw)));
      } else {
        const unsigned int n = lzf_decompress(
            packed.data(), static_cast<unsigned int>(packed.size()), unpacked_.data(), raw);
        if (n != raw) {
          return Unexpected(
              Corrupt(fmt::format("geometry lzf body: decompressed {} bytes, "
                                  "raw_size is {}",
                                  n, raw)));
        }
      }
    } else {
      uLongf dest = raw;
      uLong src = static_cast<uLong>(packed.size());
      const int rc = uncompress2(unpacked_.data(), &dest, packed.data(), &src);
      if ((rc != Z_OK && !(rc == Z_BUF_ERROR && raw == 0)) || dest != raw || src != packed.size()) {
        return Unexpected(
            Corrupt(fmt::format("geometry zlib body: {} (decompressed {} of raw_size "
                                "{}, read {} of {} bytes)",
                                zError(rc), dest, raw, src, packed.size())));
      }
    }
    const std::uint8_t* p = unpacked_.data();
    for (Eigen::Vector3f& x : mesh.positions) {
      for (int a = 0; a < 3; ++a, p += 4) x[a] = LoadF32(p);
    }
    if (l.colors) {
      std::memcpy(mesh.colors.data(), p, l.nv * 3);
      p += l.nv * 3;
    }
    if (l.camera) {
      std::memcpy(mesh.source_camera.data(), p, l.nv);
      p += l.nv;
    }
    if (l.uvs) {
      for (Eigen::Vector2f& u : mesh.uvs) {
        for (int a = 0; a < 2; ++a, p += 4) u[a] = LoadF32(p);
      }
    }
    for (std::size_t t = 0; t < l.nt; ++t) {
      for (int k = 0; k < 3; ++k, p += 4) {
        const std::uint32_t i = Load32(p);
        if (i >= l.nv) {
          return Unexpected(
              Corrupt(fmt::format("geometry raw body: triangle {} index {} is not "
                                  "below num_vertices {}",
                                  t, i, l.nv)));
        }
        mesh.triangles[t][k] = i;
      }
    }
    for (std::size_t v = 0; v < l.nv; ++v) {
      if (!mesh.positions[v].allFinite()) {
        return Unexpected(Corrupt(fmt::format("geometry raw body: position {} is not finite", v)));
      }
    }
    return {};
  }

  // meshopt
  std::span<const std::uint8_t> streams = body;
  if (bytes[2] & kZstdBody) {
    if (body.size() < 4) return Unexpected(Corrupt("geometry zstd body: raw_size truncated"));
    const std::uint32_t raw = Load32(body.data());
    if (raw > l.MeshoptStreamsBound()) {
      return Unexpected(
          Corrupt(fmt::format("geometry zstd body: raw_size {} exceeds the bound {} "
                              "of the header's counts",
                              raw, l.MeshoptStreamsBound())));
    }
    unpacked_.resize(raw);
    const std::size_t n = ZSTD_decompress(unpacked_.data(), raw, body.data() + 4, body.size() - 4);
    if (ZSTD_isError(n) || n != raw) {
      return Unexpected(
          Corrupt(fmt::format("geometry zstd body: {} (raw_size {})",
                              ZSTD_isError(n) ? ZSTD_getErrorName(n) : "short", raw)));
    }
    streams = unpacked_;
  }
  std::size_t at = 0;
  auto get_stream = [&](std::string_view name, std::size_t stride) -> Status {
    TELEMESH_ASSIGN_OR_RETURN(const auto s, ReadStream(streams, at, name));
    stream_.resize(l.nv * stride);
    if (meshopt_decodeVertexBuffer(stream_.data(), l.nv, stride, s.data(), s.size()) != 0) {
      return Unexpected(
          Corrupt(fmt::format("geometry {} stream: meshopt vertex data of {} bytes "
                              "is malformed for {} vertices",
                              name, s.size(), l.nv)));
    }
    return {};
  };
  TELEMESH_RETURN_IF_ERROR(get_stream("position", kPositionStride));
  {
    const float levels = static_cast<float>(Levels(info.position_bits));
    Eigen::Vector3f step;
    for (int a = 0; a < 3; ++a) step[a] = info.extent[a] / levels;
    for (std::size_t v = 0; v < l.nv; ++v) {
      const std::uint8_t* q = stream_.data() + v * kPositionStride;
      for (int a = 0; a < 3; ++a) {
        mesh.positions[v][a] = info.origin[a] + static_cast<float>(Load16(q + 2 * a)) * step[a];
      }
    }
  }
  if (l.colors || l.camera) {
    TELEMESH_RETURN_IF_ERROR(get_stream("attribute", kAttributeStride));
    const std::uint32_t clevels = Levels(info.color_bits);
    for (std::size_t v = 0; v < l.nv; ++v) {
      const std::uint8_t* q = stream_.data() + v * kAttributeStride;
      if (l.colors) {
        mesh.colors[v] = {DequantizeColor(q[0], clevels), DequantizeColor(q[1], clevels),
                          DequantizeColor(q[2], clevels)};
      }
      if (l.camera) mesh.source_camera[v] = q[3];
    }
  }
  if (l.uvs) {
    TELEMESH_RETURN_IF_ERROR(get_stream("uv", kUvStride));
    const std::uint32_t ulevels = Levels(info.uv_bits);
    for (std::size_t v = 0; v < l.nv; ++v) {
      const std::uint8_t* q = stream_.data() + v * kUvStride;
      mesh.uvs[v] = {Dequantize(Load16(q), ulevels), Dequantize(Load16(q + 2), ulevels)};
    }
  }
  TELEMESH_ASSIGN_OR_RETURN(const auto index_bytes, ReadStream(streams, at, "index"));
  if (at != streams.size()) {
    return Unexpected(
        Corrupt(fmt::format("geometry meshopt body: {} trailing bytes", streams.size() - at)));
  }
  auto* tri = reinterpret_cast<std::uint32_t*>(mesh.triangles.data());
  if (meshopt_decodeIndexBuffer(tri, l.nt * 3, 4, index_bytes.data(), index_bytes.size()) != 0) {
    return Unexpected(
        Corrupt(fmt::format("geometry index stream: meshopt index data of {} bytes "
                            "is malformed for {} triangles",
                            index_bytes.size(), l.nt)));
  }
  for (std::size_t i = 0; i < l.nt * 3; ++i) {
    if (tri[i] >= l.nv) {
      return Unexpected(
          Corrupt(fmt::format("geometry index stream: triangle {} index {} is not "
                              "below num_vertices {}",
                              i / 3, tri[i], l.nv)));
    }
  }
  return {};
}

}  // namespace telemesh::codec
