// Relay recordings (docs/relay.md, "Recording"): raw wire messages back to back, as the relay
// received them from one publisher after mapping capture times onto its clock.
#pragma once

#include <cstddef>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/transport/client.hpp"

namespace telemesh::transport {

struct ReplayResult {
  std::size_t messages = 0;  // sent
  std::size_t skipped = 0;   // connection messages (hello, welcome, bye, ...) not re-sent
};

// Publishes a recording's StreamInfo, frames, audio and map updates again through `client` (a
// connected publisher): sender ids become the client's, capture times are shifted so the first
// message is "now" on this host's clock. `realtime` keeps the recorded spacing; otherwise as fast
// as the client's queue takes them (Send is retried while the queue is full, never dropped).
Expected<ReplayResult> ReplayRecording(const std::string& path, Client& client, bool realtime);

}  // namespace telemesh::transport
