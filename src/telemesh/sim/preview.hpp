// A contact sheet of what each camera of a frame set sees: one row per camera, colour-mapped depth
// beside colour.
#pragma once

#include "telemesh/core/frame.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::sim {

// Depth is mapped from the sensor's range (near = warm, far = cool, no measurement = black,
// Google's Turbo colour map); colour is scaled to the depth image's height. `out` is resized.
void ContactSheet(const FrameSet& set, const Rig& rig, ColorImage& out);

}  // namespace telemesh::sim
