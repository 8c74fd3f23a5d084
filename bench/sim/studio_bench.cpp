// Google Benchmark of the studio renderer: one frame set of the front-back rig (two cameras) per
// iteration.
#include <benchmark/benchmark.h>

#include "telemesh/sim/studio.hpp"

namespace {

using telemesh::sim::ColorMode;

void RenderStudio(benchmark::State& state, const char* profile, ColorMode color) {
  const telemesh::Parallel pool(static_cast<int>(state.range(0)));
  telemesh::sim::StudioConfig config;
  config.profile = profile;
  config.color = color;
  auto studio = telemesh::sim::Studio::Create(config, pool);
  if (!studio) {
    state.SkipWithError(studio.error().ToString().c_str());
    return;
  }
  telemesh::FrameSet set;
  std::int64_t index = 0;
  for (auto _ : state) {
    (void)(*studio)->Render(index++, pool, set);
    benchmark::DoNotOptimize(set.frames[0].depth.raw.data());
  }
  // Camera frames (depth + colour of one camera) per second.
  state.counters["camera_frames"] =
      benchmark::Counter(static_cast<double>(index) * 2.0, benchmark::Counter::kIsRate);
}

void BM_KinectV2Registered(benchmark::State& s) {
  RenderStudio(s, "kinect-v2", ColorMode::kRegistered);
}
void BM_KinectV2Native(benchmark::State& s) { RenderStudio(s, "kinect-v2", ColorMode::kNative); }
void BM_KinectV2DepthOnly(benchmark::State& s) { RenderStudio(s, "kinect-v2", ColorMode::kNone); }
void BM_KinectV1(benchmark::State& s) { RenderStudio(s, "kinect-v1", ColorMode::kNative); }
void BM_RealsenseD435(benchmark::State& s) {
  RenderStudio(s, "realsense-d435", ColorMode::kNative);
}
void BM_ZedMini(benchmark::State& s) { RenderStudio(s, "zed-mini", ColorMode::kNative); }

// Argument: threads.
BENCHMARK(BM_KinectV2Registered)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_KinectV2Native)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_KinectV2DepthOnly)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_KinectV1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_RealsenseD435)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ZedMini)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
