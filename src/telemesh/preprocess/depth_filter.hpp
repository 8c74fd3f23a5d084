// Depth clean-up before fusion.
#pragma once

#include <cstdint>

#include "telemesh/core/image.hpp"

namespace telemesh::preprocess {

struct FlyingPixelConfig {
  float relative_jump =
      0.03f;  // a neighbour this much nearer or farther (as a fraction of depth) is an edge
  float min_jump_m = 0.02f;    // never call a jump below this an edge (sensor noise)
  int min_far_neighbours = 1;  // how many of the 8 neighbours must jump for the pixel to go
};

// Removes pixels at depth discontinuities (set to 0), where time-of-flight and stereo sensors
// report "flying" depths between the foreground and the background (Lindner et al. 2010; the edge
// test of KinectFusion's preprocessing). `scratch` is reused between calls. Returns the number of
// pixels removed.
std::int64_t RemoveFlyingPixels(DepthImage& depth, const FlyingPixelConfig& config,
                                Image<std::uint16_t>& scratch);

}  // namespace telemesh::preprocess
