#include "telemesh/preprocess/depth_filter.hpp"

#include <algorithm>
#include <cmath>

namespace telemesh::preprocess {

std::int64_t RemoveFlyingPixels(DepthImage& depth, const FlyingPixelConfig& config,
                                Image<std::uint16_t>& scratch) {
  const int w = depth.width(), h = depth.height();
  scratch = depth.raw;  // the test reads the unfiltered image, so removal does not cascade
  const float min_jump = config.min_jump_m * depth.units_per_m;
  std::int64_t removed = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const std::uint16_t d = scratch(x, y);
      if (d == 0) continue;
      const float limit = std::max(min_jump, config.relative_jump * static_cast<float>(d));
      int far = 0;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if ((dx == 0 && dy == 0) || !scratch.Contains(x + dx, y + dy)) continue;
          const std::uint16_t n = scratch(x + dx, y + dy);
          // A missing neighbour does not make an edge: holes are common inside surfaces.
          if (n != 0 && std::abs(static_cast<float>(n) - static_cast<float>(d)) > limit) ++far;
        }
      }
      if (far >= config.min_far_neighbours) {
        depth.raw(x, y) = 0;
        ++removed;
      }
    }
  }
  return removed;
}

}  // namespace telemesh::preprocess
