// Seed 002's setting for benchmarks: the simulated ZED Mini at the desk (a webcam on a monitor,
// one waving person, about 105K foreground points, seed 002 Table I), without colour.
#pragma once

#include <vector>

#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::testing {

struct DeskCapture {
  Rig rig;
  std::vector<FrameSet> sets;  // empty when the studio did not render
};

// The first `frames` frame sets of the desk studio, rendered on two threads.
inline DeskCapture RenderDesk(int frames) {
  DeskCapture d;
  const Parallel pool(2);
  sim::StudioConfig config;
  config.rig = "desk";
  config.profile = "zed-mini";
  config.color = sim::ColorMode::kNone;
  auto studio = sim::Studio::Create(config, pool);
  if (!studio) return d;
  d.rig = (*studio)->rig();
  for (int i = 0; i < frames; ++i) {
    FrameSet set;
    if (!(*studio)->Render(i, pool, set)) return DeskCapture{};
    d.sets.push_back(std::move(set));
  }
  return d;
}

}  // namespace telemesh::testing
