// Lidar codec decoder on arbitrary bytes; a decoded scan must re-encode and decode to as many
// points.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "telemesh/fleet/lidar_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::fleet;
  auto scan = DecodeLidarScan({data, size});
  if (!scan) return 0;
  auto again = EncodeLidarScan(*scan);
  if (!again) return 0;  // e.g. a decoded ring beyond the image: refused, never UB
  auto back = DecodeLidarScan(*again);
  if (!back || back->cloud.size() != scan->cloud.size()) std::abort();
  return 0;
}
