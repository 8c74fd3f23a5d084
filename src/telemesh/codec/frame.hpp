// One mesh frame's payload (the kMeshFrame message, docs/codec.md): a 16-byte versioned header, a
// geometry section (codec/mesh_codec.hpp) and an appearance section. Every frame is a keyframe:
// it decodes alone, so a lost frame never corrupts later ones.
//
// Appearance:
//   none    geometry only
//   vertex  per-vertex colours in the geometry
//   views   the cameras' tiled colour texture: only its crops (the rectangles the mesh's UVs
//           reach) travel, each as one JPEG, with the texture's size and each crop's rectangle;
//           the geometry carries each vertex's source camera and, optionally, its UVs (else the
//           receiver recomputes them from the rig, texture::ComputeReceiverUvs).
// The decoder rebuilds the mesh and a texture of the sent size, black outside the crops.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "telemesh/codec/mesh_codec.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::codec {

enum class Appearance : std::uint8_t { kNone = 0, kVertex = 1, kViews = 2 };
// "none", "vertex", "views".
std::string_view AppearanceName(Appearance appearance);
// The inverse; kInvalidArgument naming the value and the choices.
Expected<Appearance> ParseAppearance(std::string_view name);

inline constexpr std::uint32_t kFrameMagic = 0x5246'4D54;  // "TMFR" in little-endian bytes
inline constexpr std::uint8_t kFrameVersion = 1;
inline constexpr std::size_t kFrameHeaderSize = 16;

// A crop of the texture, in the texture's pixels (a camera's crop moved by its tile's offset).
struct TextureRegion {
  std::uint8_t camera = kNoCamera;
  int x = 0, y = 0, width = 0, height = 0;
  friend bool operator==(const TextureRegion&, const TextureRegion&) = default;
};

struct FrameConfig {
  GeometryConfig geometry;  // its send_* flags are set from `appearance`
  Appearance appearance = Appearance::kVertex;
  int jpeg_quality = 75;  // views: 1-100
  bool send_uvs = false;  // views: send UVs rather than leave them to the receiver
};

// Bytes of each part of an encoded frame.
struct FrameSizes {
  std::size_t geometry = 0;
  std::size_t appearance = 0;
  std::size_t total() const { return kFrameHeaderSize + geometry + appearance; }
};

// Encodes frames, reusing its buffers (geometry scratch, the JPEG compressor) from call to call:
// once warm it allocates nothing for frames no larger than before. One per thread.
class FrameEncoder {
 public:
  // Replaces `out` with the payload (its allocation is kept). views: `texture` is the tiled image
  // and `regions` the crops to send (each non-empty, inside the texture; at most 255); ignored
  // otherwise. kInvalidArgument naming the config field or region.
  Expected<FrameSizes> Encode(const TriangleMesh& mesh, ImageView<const Rgb8> texture,
                              std::span<const TextureRegion> regions, const FrameConfig& config,
                              std::vector<std::uint8_t>& out);
  // Input vertex i is decoded vertex remap()[i] (GeometryEncoder::remap).
  std::span<const std::uint32_t> remap() const { return geometry_.remap(); }

 private:
  GeometryEncoder geometry_;
  io::JpegEncoder jpeg_;
  std::vector<std::uint8_t> scratch_;
};

struct FrameLimits {
  GeometryLimits geometry;
  std::int64_t max_texture_pixels = std::int64_t{1} << 25;  // 32 Mpixel: eight 4K cameras
};

struct DecodedFrame {
  TriangleMesh mesh;   // no normals: the receiver computes them
  ColorImage texture;  // views: the sent size, black outside `regions`; else empty
  std::vector<TextureRegion> regions;
  Appearance appearance = Appearance::kNone;
  GeometryBackend backend = GeometryBackend::kMeshopt;
  bool uvs_sent = false;
  FrameSizes sizes;
};

// Decodes frame payloads into a caller's DecodedFrame, reusing its allocations. Thread-safety: one
// per thread. Errors (kCorrupt, kOutOfRange, kUnsupported) name the section, field and value; on
// error `out` holds unspecified contents. Draco geometry is refused unless `allow_draco` (it is
// not hardened against untrusted input; a relay never decodes it).
class FrameDecoder {
 public:
  Status Decode(std::span<const std::uint8_t> payload, DecodedFrame& out,
                const FrameLimits& limits = {}, bool allow_draco = false);

 private:
  GeometryDecoder geometry_;
};

}  // namespace telemesh::codec
