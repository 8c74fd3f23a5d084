#include "frame_range.hpp"

#include <algorithm>
#include <charconv>

#include <fmt/format.h>

namespace telemesh::app {

std::int64_t FrameRange::Count(std::int64_t source_size) const {
  if (source_size >= 0) {
    const std::int64_t last = end >= 0 ? std::min(end, source_size) : source_size;
    return std::max<std::int64_t>(0, last - first);
  }
  return end >= 0 ? end - first : -1;
}

Expected<FrameRange> ParseRange(const std::string& text) {
  const auto colon = text.find(':');
  const auto number = [&](const std::string& s, std::int64_t fallback) -> Expected<std::int64_t> {
    if (s.empty()) return fallback;
    std::int64_t v = 0;
    const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || p != s.data() + s.size() || v < 0) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("--frames: '{}' is not a frame range A:B (non-negative "
                                   "integers, either may be empty)",
                                   text));
    }
    return v;
  };
  FrameRange r;
  if (colon == std::string::npos) {  // a single frame
    TELEMESH_ASSIGN_OR_RETURN(r.first, number(text, 0));
    r.end = r.first + 1;
    return r;
  }
  TELEMESH_ASSIGN_OR_RETURN(r.first, number(text.substr(0, colon), 0));
  TELEMESH_ASSIGN_OR_RETURN(r.end, number(text.substr(colon + 1), -1));
  if (r.end >= 0 && r.end <= r.first) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("--frames: '{}' is empty (B must be greater than A)", text));
  }
  return r;
}

}  // namespace telemesh::app
