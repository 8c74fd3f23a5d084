// The geometry codec of a mesh frame (docs/codec.md): positions quantized in the mesh's bounding
// box, triangles, and optional per-vertex colours, source cameras and UVs, in one self-describing
// section. The API follows meshoptimizer's: the caller owns the output buffer and sizes it with
// GeometryEncodeBound(); the decoder distrusts its input (every count and size is checked before
// it is used, errors name the field and its value) for every backend but draco.
//
// Normals are never sent: the receiver recomputes them (TriangleMesh::ComputeVertexNormals).
//
// Error bounds (per axis, for every backend but the raw ones, which are lossless):
//   position: extent / (2^position_bits - 1) / 2, extent = the bounding box's size on that axis
//   uv:       1 / (2^uv_bits - 1) / 2 (UVs are clamped to [0, 1] first)
//   colour:   exact at colour_bits = 8; else within 255 / (2^colour_bits - 1) / 2 per channel
//   source camera: exact
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh::codec {

enum class GeometryBackend : std::uint8_t {
  kMeshopt = 1,  // meshoptimizer's vertex and index codecs on quantized streams (default)
  kDraco = 2,    // Draco edgebreaker: smallest, slowest; NOT hardened against untrusted input
  kRawLzf = 3,   // float positions, u32 indices, attributes as they are, LZF-compressed
  kRawZlib = 4,  // the same layout, zlib-compressed
};
// "meshopt", "draco", "raw+lzf", "raw+zlib".
std::string_view GeometryBackendName(GeometryBackend backend);
// The inverse; kInvalidArgument naming the value and the choices.
Expected<GeometryBackend> ParseGeometryBackend(std::string_view name);
// False for draco in a build without libdraco.
bool GeometryBackendAvailable(GeometryBackend backend);

struct GeometryConfig {
  GeometryBackend backend = GeometryBackend::kMeshopt;
  int position_bits = 14;  // 1-16 per axis: 2 m at 14 bits is a 122 µm step
  int color_bits = 8;      // 1-8 per channel; 8 is lossless
  int uv_bits = 12;        // 1-16 per coordinate
  // Which attributes to send when the mesh has them (an absent one is never sent).
  bool send_colors = true;
  bool send_source_camera = true;
  bool send_uvs = true;
  // meshopt: reorder triangles for a vertex cache (meshopt_optimizeVertexCacheFifo, 16 entries)
  // and vertices for fetch order (meshopt_optimizeVertexFetchRemap) first; both codecs compress
  // better on that order. Unreferenced vertices are dropped by it.
  bool reorder = true;
  // meshopt: zstd on top of the encoded streams at this level (1-19), 0 = off.
  int zstd_level = 0;
};

// Largest counts a decoder accepts; larger headers are refused before anything is allocated.
struct GeometryLimits {
  std::uint32_t max_vertices = 4u << 20;
  std::uint32_t max_triangles = 8u << 20;
};

// Bytes of the geometry section's fixed header.
inline constexpr std::size_t kGeometryHeaderSize = 40;

// Upper bound of the encoded size of a mesh with these counts and attributes (all sent) under
// `config`, for sizing the output buffer.
std::size_t GeometryEncodeBound(std::size_t num_vertices, std::size_t num_triangles,
                                const GeometryConfig& config);

// Encodes meshes, reusing its scratch buffers from call to call (allocation-free once warm for
// meshes no larger than before). One per thread.
class GeometryEncoder {
 public:
  // Encodes `mesh` (which must pass TriangleMesh::Validate; counts below 2^32) into `out`, which
  // must hold GeometryEncodeBound(...) bytes; returns the bytes written. kInvalidArgument for a
  // bad config or mesh, kUnsupported for draco in a build without it.
  Expected<std::size_t> Encode(const TriangleMesh& mesh, const GeometryConfig& config,
                               std::span<std::uint8_t> out);
  // After Encode: input vertex i is decoded vertex remap()[i], or ~0u when it was dropped
  // (unreferenced). Identity for the raw backends; empty for draco (it reorders on its own).
  std::span<const std::uint32_t> remap() const { return remap_; }

 private:
  std::vector<std::uint32_t> remap_;
  std::vector<std::uint32_t> indices_;
  std::vector<std::uint8_t> stream_;
  std::vector<std::uint8_t> packed_;
};

// What a geometry section holds, from its header alone (validated).
struct GeometryInfo {
  GeometryBackend backend = GeometryBackend::kMeshopt;
  std::uint32_t num_vertices = 0;
  std::uint32_t num_triangles = 0;
  bool colors = false, source_camera = false, uvs = false;
  int position_bits = 0, color_bits = 0, uv_bits = 0;
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();  // the quantization box's minimum corner
  Eigen::Vector3f extent = Eigen::Vector3f::Zero();  // its size
};
Expected<GeometryInfo> ParseGeometryHeader(std::span<const std::uint8_t> bytes,
                                           const GeometryLimits& limits = {});

// Decodes a geometry section that fills `bytes` into `mesh` (attributes not sent end empty,
// normals included), reusing its allocations and the decoder's scratch. Thread-safety: one per
// thread. kCorrupt / kOutOfRange / kUnsupported naming the field and value; on error `mesh` holds
// unspecified contents. Draco input is decoded only when `allow_draco` is set: Debian's libdraco
// 1.5.5 decoder is not hardened against malicious input.
class GeometryDecoder {
 public:
  Status Decode(std::span<const std::uint8_t> bytes, TriangleMesh& mesh,
                const GeometryLimits& limits = {}, bool allow_draco = false);

 private:
  std::vector<std::uint8_t> stream_;
  std::vector<std::uint8_t> unpacked_;
};

}  // namespace telemesh::codec
