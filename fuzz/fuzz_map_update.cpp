// Fuzzes the map update decoder and the scan state parser (codec/map_update.hpp): the framing of
// block entries, each block's geometry section, the trajectory and the JPEG's bounds.
#include <cstddef>
#include <cstdint>
#include <span>

#include "telemesh/codec/map_update.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::codec;
  const std::span<const std::uint8_t> bytes(data, size);
  // Small limits keep each input's allocations small; the checks are the same.
  MapUpdateLimits limits;
  limits.max_blocks = 1u << 12;
  limits.geometry.max_vertices = 1u << 16;
  limits.geometry.max_triangles = 1u << 17;
  static MapUpdateDecoder decoder;
  static DecodedMapUpdate update;
  (void)decoder.Decode(bytes, update, limits);
  static ScanState state;
  (void)ParseScanState(bytes, state, {.max_trajectory = 1u << 12, .max_jpeg_bytes = 1u << 20});
  return 0;
}
