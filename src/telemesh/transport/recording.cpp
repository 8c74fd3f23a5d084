// Replays a relay recording through a client (docs/relay.md, "Recording").
#include "telemesh/transport/recording.hpp"

#include <chrono>
#include <cstdio>
#include <thread>
#include <vector>

#include "telemesh/codec/wire.hpp"
#include "telemesh/transport/clock.hpp"

namespace telemesh::transport {

Expected<ReplayResult> ReplayRecording(const std::string& path, Client& client, bool realtime) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return MakeError(ErrorCode::kNotFound, path + ": cannot open the recording");
  codec::WireLimits limits;
  codec::StreamParser parser(limits);
  std::vector<std::uint8_t> chunk(1 << 16), out;
  ReplayResult result;
  std::int64_t first_capture = 0, start_ns = 0;
  bool have_first = false;
  for (;;) {
    const std::size_t n = std::fread(chunk.data(), 1, chunk.size(), f);
    if (n == 0) break;
    parser.Feed(std::span<const std::uint8_t>(chunk.data(), n));
    for (;;) {
      auto next = parser.Next();
      if (!next) {
        std::fclose(f);
        return Unexpected(next.error().WithContext(path));
      }
      if (!next->ready) break;
      codec::MessageHeader h = next->message.header;
      using codec::MessageType;
      if (h.type != MessageType::kStreamInfo && h.type != MessageType::kMeshFrame &&
          h.type != MessageType::kAudio && h.type != MessageType::kMapUpdate) {
        ++result.skipped;
        continue;
      }
      h.sender_id = client.client_id();
      if (h.type != MessageType::kStreamInfo) {
        if (!have_first) {
          have_first = true;
          first_capture = h.capture_time_ns;
          start_ns = NowNs();
        }
        const std::int64_t due = start_ns + (h.capture_time_ns - first_capture);
        if (realtime) {
          const std::int64_t wait = due - NowNs();
          if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
        }
        h.capture_time_ns = due;  // on this host's capture clock
      }
      out.clear();
      codec::AppendMessage(h, next->message.payload, out);
      auto shared = std::make_shared<const std::vector<std::uint8_t>>(out);
      // A recording is replayed whole: wait for room in the queue rather than drop.
      const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (!client.Send(shared)) {
        if (std::chrono::steady_clock::now() > give_up) {
          std::fclose(f);
          return MakeError(ErrorCode::kIo, path + ": the connection does not take more messages");
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
      ++result.messages;
    }
  }
  std::fclose(f);
  if (parser.buffered() != 0)
    return MakeError(ErrorCode::kCorrupt, path + ": ends inside a message (" +
                                              std::to_string(parser.buffered()) + " bytes)");
  return result;
}

}  // namespace telemesh::transport
