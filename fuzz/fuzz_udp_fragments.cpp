// Fuzzes the datagram reassembler (codec/fragments.hpp): the input is cut into datagrams (a
// length byte before each), fed with a clock that advances, so that slots fill, time out and
// complete; every completed message must have passed ParseMessage, and memory stays bounded.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <vector>

#include "telemesh/codec/fragments.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::codec;
  ReassemblyConfig config;
  config.max_in_flight = 4;
  config.limits.max_payload = 1u << 16;
  Reassembler r(config);
  std::vector<std::uint8_t> message;
  const std::span<const std::uint8_t> bytes(data, size);
  std::int64_t now_ns = 0;
  std::size_t at = 0;
  while (at < size) {
    // Two length bytes, then that many bytes (or what is left) form one datagram.
    const std::size_t want =
        at + 1 < size ? (std::size_t{data[at]} | std::size_t{data[at + 1]} << 8) : 0;
    at += 2;
    if (at > size) break;
    const std::size_t n = std::min(want, size - at);
    auto done = r.Add(bytes.subspan(at, n), now_ns, message);
    if (done && *done && !ParseMessage(message, config.limits)) std::abort();
    if (r.in_flight() > config.max_in_flight) std::abort();
    at += n;
    now_ns += 50'000'000;
  }
  return 0;
}
