// Fuzzes the wire format's parsers (codec/wire.hpp, codec/messages.hpp): one message, the stream
// splitter fed in pieces, and the JSON messages' payloads.
#include <cstddef>
#include <cstdint>
#include <span>

#include "telemesh/codec/messages.hpp"
#include "telemesh/codec/wire.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::codec;
  const std::span<const std::uint8_t> bytes(data, size);
  WireLimits limits;
  limits.max_payload = 1u << 20;
  if (auto m = ParseMessage(bytes, limits)) {
    switch (m->header.type) {
      case MessageType::kHello:
        (void)ParseHello(m->payload);
        break;
      case MessageType::kWelcome:
        (void)ParseWelcome(m->payload);
        break;
      case MessageType::kStreamInfo:
        (void)ParseStreamInfo(m->payload);
        break;
      case MessageType::kStats:
        (void)ParseStats(m->payload);
        break;
      case MessageType::kControl:
        (void)ParseControl(m->payload);
        break;
      case MessageType::kBye:
        (void)ParseBye(m->payload);
        break;
      case MessageType::kError:
        (void)ParseErrorMessage(m->payload);
        break;
      default:
        break;
    }
  }
  // The payload parsers straight on the input too (the checksum would hide them from the fuzzer).
  (void)ParseHello(bytes);
  (void)ParseStreamInfo(bytes);
  (void)ParseStats(bytes);
  // The stream splitter, fed in pieces of a size the first byte picks.
  StreamParser parser(limits);
  const std::size_t piece = size ? 1 + data[0] % 64 : 1;
  for (std::size_t at = 0; at < size; at += piece) {
    parser.Feed(bytes.subspan(at, std::min(piece, size - at)));
    for (;;) {
      auto r = parser.Next();
      if (!r || !r->ready) break;
    }
  }
  return 0;
}
