// Fuzzes the mesh frame decoder (codec/frame.hpp) and the geometry decoder on its own
// (codec/mesh_codec.hpp): the meshopt, raw+lzf and raw+zlib paths and the views texture's JPEG
// crops. Draco is refused without being decoded (not hardened), as on a relay or viewer.
#include <cstddef>
#include <cstdint>
#include <span>

#include "telemesh/codec/frame.hpp"
#include "telemesh/codec/mesh_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::codec;
  const std::span<const std::uint8_t> bytes(data, size);
  // Small limits keep each input's allocations small; the checks are the same.
  FrameLimits limits;
  limits.geometry.max_vertices = 1u << 16;
  limits.geometry.max_triangles = 1u << 17;
  limits.max_texture_pixels = 1 << 20;
  static FrameDecoder frames;
  static DecodedFrame frame;
  (void)frames.Decode(bytes, frame, limits);
  static GeometryDecoder geometry;
  static telemesh::TriangleMesh mesh;
  (void)geometry.Decode(bytes, mesh, limits.geometry);
  return 0;
}
