// The whole capture pipeline per frame on seed 002's setting: the simulated ZED Mini upper body
// (desk rig, 1280 x 720, about 105K foreground points) with the occupancy method at 1 cm and 5 mm,
// on 1 and 2 threads. Twelve frame sets are rendered once; each iteration processes the next one
// with the same pipeline (buffers reused, as live). Counters give each stage's mean time (ms).
#include <benchmark/benchmark.h>

#include "support/desk_studio.hpp"
#include "telemesh/pipeline/capture.hpp"

namespace telemesh::pipeline {
namespace {

const testing::DeskCapture& DeskFrames() {
  static const testing::DeskCapture desk = testing::RenderDesk(12);
  return desk;
}

void BM_DeskOccupancy(benchmark::State& state) {
  const testing::DeskCapture& desk = DeskFrames();
  if (desk.sets.empty()) {
    state.SkipWithError("the desk studio did not render");
    return;
  }
  CaptureConfig config;
  config.method = SurfaceMethod::kOccupancy;
  config.voxel_m = static_cast<float>(state.range(0)) * 0.001f;
  const Parallel pool(static_cast<int>(state.range(1)));
  CapturePipeline pipeline(desk.rig, config);
  for (const FrameSet& set : desk.sets) (void)pipeline.Process(set, pool);  // first touch
  StageTimes sum;
  std::size_t points = 0, triangles = 0, frame = 0;
  CaptureResult r;  // reused, as a live loop does
  for (auto _ : state) {
    pipeline.Process(desk.sets[frame++ % desk.sets.size()], pool, r);
    sum.undistort_ms += r.times.undistort_ms;
    sum.segment_ms += r.times.segment_ms;
    sum.fuse_ms += r.times.fuse_ms;
    sum.mesh_ms += r.times.mesh_ms;
    sum.cleanup_ms += r.times.cleanup_ms;
    points += r.points;
    triangles += r.mesh.triangles.size();
  }
  const auto n = static_cast<double>(std::max<std::size_t>(frame, 1));
  state.counters["undistort_ms"] = sum.undistort_ms / n;
  state.counters["segment_ms"] = sum.segment_ms / n;
  state.counters["fuse_ms"] = sum.fuse_ms / n;
  state.counters["mesh_ms"] = sum.mesh_ms / n;
  state.counters["cleanup_ms"] = sum.cleanup_ms / n;
  state.counters["points"] = static_cast<double>(points) / n;
  state.counters["triangles"] = static_cast<double>(triangles) / n;
}
// Arguments: voxel (mm), threads.
BENCHMARK(BM_DeskOccupancy)
    ->Args({10, 1})
    ->Args({10, 2})
    ->Args({5, 1})
    ->Args({5, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace telemesh::pipeline
