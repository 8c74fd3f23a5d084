// Fuzzes the fleet map node decoder and the robots' state parser (codec/map_node.hpp): part
// headers, zlib streams against their raw_size, counts against sizes, indices against the vertex
// count.
#include <cstddef>
#include <cstdint>
#include <span>

#include "telemesh/codec/map_node.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::codec;
  const std::span<const std::uint8_t> bytes(data, size);
  // A small raw limit keeps each input's allocations small; the checks are the same.
  static MapNode node;
  (void)DecodeMapNode(bytes, node, {.max_raw_bytes = 1u << 20});
  static std::vector<FleetRobotState> robots;
  (void)ParseFleetRobots(bytes, robots);
  return 0;
}
