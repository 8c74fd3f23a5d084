// HDL-32E packet decoder on arbitrary bytes (the first 1206 of the input), and the pcap reader over
// the whole input (libpcap through fmemopen): errors, never UB, and a bounded number of
// revolutions.
#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "telemesh/io/velodyne.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::io;
  LidarScan scan;
  auto p = ParseHdl32Packet({data, std::min(size, kHdl32PacketBytes)});
  if (p) AppendHdl32Points(*p, 0.0, scan);
  Hdl32PcapReader r;
  if (r.OpenMemory({data, size}, "fuzz.pcap")) {
    for (int i = 0; i < 64; ++i) {
      auto more = r.Next(scan);
      if (!more || !*more) break;
    }
  }
  return 0;
}
