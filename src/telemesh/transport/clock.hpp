// The capture clock: senders stamp frames with it, the relay maps each sender's stamps onto its
// own.
#pragma once

#include <cstdint>

namespace telemesh::transport {

// Nanoseconds of the monotonic (steady) clock of this host. Never jumps; comparable only with
// values from the same host (the relay turns them into relay-clock values with a clock offset).
std::int64_t NowNs();

}  // namespace telemesh::transport
