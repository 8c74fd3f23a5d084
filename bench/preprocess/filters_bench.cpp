// Depth clean-up per frame: flying-pixel removal on a ZED Mini sized (1280 x 720) and a Kinect v2
// sized (512 x 424) depth image of a person-sized ellipse in front of a wall, with 1 % holes, on 1
// and 2 threads; and the pipeline's default clean-up (range gate, then flying pixels) as two steps
// on a copy of the frame against the fused pass, over the whole image and over the ellipse's box
// only. The scratch image is reused across iterations, as the pipeline reuses it.
#include <random>

#include <benchmark/benchmark.h>

#include "telemesh/preprocess/depth_filter.hpp"

namespace telemesh::preprocess {
namespace {

DepthImage Scene(int w, int h) {
  DepthImage d{Image<std::uint16_t>(w, h), 1000.0f};
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float ex =
          (static_cast<float>(x) - 0.5f * static_cast<float>(w)) / (0.2f * static_cast<float>(w));
      const float ey =
          (static_cast<float>(y) - 0.5f * static_cast<float>(h)) / (0.45f * static_cast<float>(h));
      const bool person = ex * ex + ey * ey < 1.0f;
      const bool hole = u(rng) < 0.01f;
      d.raw(x, y) = hole ? std::uint16_t{0} : static_cast<std::uint16_t>(person ? 1200 : 3000);
    }
  return d;
}

void BM_RemoveFlyingPixels(benchmark::State& state) {
  const int w = static_cast<int>(state.range(0)), h = static_cast<int>(state.range(1));
  const DepthImage input = Scene(w, h);
  DepthImage depth = input;
  Image<std::uint16_t> scratch;
  const Parallel pool(static_cast<int>(state.range(2)));
  for (auto _ : state) {
    state.PauseTiming();
    depth.raw = input.raw;  // reused buffer, same size: no allocation
    state.ResumeTiming();
    benchmark::DoNotOptimize(RemoveFlyingPixels(depth, {}, scratch, pool));
  }
  state.SetItemsProcessed(state.iterations() * w * h);
}
BENCHMARK(BM_RemoveFlyingPixels)
    ->Args({1280, 720, 1})
    ->Args({1280, 720, 2})
    ->Args({512, 424, 1})
    ->Args({512, 424, 2})
    ->Unit(benchmark::kMicrosecond);

// Arguments: width, height, threads, mode (0: copy + GateDepth + RemoveFlyingPixels, 1: the
// fused pass over the whole image, 2: the fused pass over the ellipse's box).
void BM_DefaultCleanup(benchmark::State& state) {
  const int w = static_cast<int>(state.range(0)), h = static_cast<int>(state.range(1));
  const DepthImage input = Scene(w, h);
  MaskImage person(w, h, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) person(x, y) = input.raw(x, y) == 1200 ? 1 : 0;
  const PixelBox box = state.range(3) == 2 ? NonZeroBox(person) : PixelBox{0, 0, w, h};
  DepthImage depth = input;
  Image<std::uint16_t> scratch;
  const Parallel pool(static_cast<int>(state.range(2)));
  const FlyingPixelConfig flying;
  for (auto _ : state) {
    if (state.range(3) == 0) {
      depth.raw = input.raw;  // the frame into the sensor's buffer (same size: no allocation)
      GateDepth(depth, 0.3f, 4.5f);
      benchmark::DoNotOptimize(RemoveFlyingPixels(depth, flying, scratch, pool));
    } else {
      benchmark::DoNotOptimize(
          GateAndRemoveFlyingPixels(input, 0.3f, 4.5f, &flying, box, depth, scratch, pool));
    }
  }
  state.counters["box_fraction"] =
      static_cast<double>(box.area()) / (static_cast<double>(w) * static_cast<double>(h));
  state.SetItemsProcessed(state.iterations() * w * h);
}
BENCHMARK(BM_DefaultCleanup)
    ->Args({1280, 720, 1, 0})
    ->Args({1280, 720, 1, 1})
    ->Args({1280, 720, 1, 2})
    ->Args({1280, 720, 2, 0})
    ->Args({1280, 720, 2, 1})
    ->Args({1280, 720, 2, 2})
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace telemesh::preprocess
