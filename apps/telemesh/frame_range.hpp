// --frames A:B for the commands that read a range of frame sets (reconstruct, scan).
#pragma once

#include <cstdint>
#include <string>

#include "telemesh/core/expected.hpp"

namespace telemesh::app {

struct FrameRange {
  std::int64_t first = 0;
  std::int64_t end = -1;  // -1 = to the end

  // How many frame sets of a source of `source_size` (-1: unknown) the range takes, or -1 when
  // that is unknown.
  std::int64_t Count(std::int64_t source_size) const;
};

// "A:B" (half open; either end may be empty) or "N" (one frame); kInvalidArgument naming --frames.
Expected<FrameRange> ParseRange(const std::string& text);

}  // namespace telemesh::app
