// Ground truth of the simulated studio for the benchmarks: rendered frame sets with the people's
// exact surface, and its part some camera sees, for every evaluated frame.
#pragma once

#include <cstddef>
#include <vector>

#include "telemesh/core/error.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::harness {

struct StudioCapture {
  std::vector<FrameSet> sets;
  std::vector<TriangleMesh> truth;     // the people's exact surface, per evaluated frame
  std::vector<TriangleMesh> visible;   // its part some camera sees (eval::VisibleSubmesh)
  std::vector<std::size_t> evaluated;  // indices into sets, ascending
  Rig rig;                             // the rig the pipeline believes
};

// Renders `frames` frame sets of `config` (colour as config.color says: 1920x1080 colour of two
// Kinect v2 is about 12 MB per set) and the ground truth of every `eval_every`-th, from the middle
// of each run of eval_every frames (none when eval_every <= 0).
Expected<StudioCapture> RenderStudio(const sim::StudioConfig& config, int frames, int eval_every,
                                     const Parallel& pool);

}  // namespace telemesh::harness
