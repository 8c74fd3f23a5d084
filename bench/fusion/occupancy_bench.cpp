// The occupancy volume (seed 002) from the foreground points of the simulated ZED Mini desk frame
// (about 105K, seed 002 Table I's count; in image order, as the pipeline hands them over), at 1 cm
// and 5 mm. One blur pass runs block-sparse (the default); two passes run on the dense grid of the
// points' box, for comparison. Volume and scratch are reused across iterations, as per frame.
#include <vector>

#include <benchmark/benchmark.h>

#include "telemesh/fusion/point_volume.hpp"
#include "telemesh/preprocess/points.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::fusion {
namespace {

const std::vector<Eigen::Vector3f>& UpperBodyPoints() {
  static const std::vector<Eigen::Vector3f> points = [] {
    const Parallel pool(2);
    sim::StudioConfig config;
    config.rig = "desk";
    config.profile = "zed-mini";
    config.color = sim::ColorMode::kNone;
    auto studio = sim::Studio::Create(config, pool);
    FrameSet set;
    if (!studio || !(*studio)->Render(0, pool, set)) return std::vector<Eigen::Vector3f>{};
    const SensorCalibration& sensor = (*studio)->rig().sensors[0];
    preprocess::PointExtractor extractor(sensor);
    PointCloud cloud;
    extractor.Extract(set.frames[0], sensor.T_rig_depth.cast<float>(),
                      {.foreground_only = true, .normals = false, .colors = false}, pool, cloud);
    return cloud.positions;
  }();
  return points;
}

// Arguments: voxel (mm), blur passes.
void BM_BuildOccupancyVolume(benchmark::State& state) {
  const float voxel = static_cast<float>(state.range(0)) * 0.001f;
  const OccupancyConfig config{.smoothing_passes = static_cast<int>(state.range(1)), .iso = 0.4f};
  TsdfVolume volume({.voxel_m = voxel, .truncation_m = 4 * voxel});
  PointVolumeScratch scratch;
  const Parallel pool(2);
  std::size_t blocks = 0;
  for (auto _ : state) {
    auto written = BuildOccupancyVolume(UpperBodyPoints(), config, volume, scratch, pool);
    blocks = written ? written->size() : 0;
    benchmark::DoNotOptimize(blocks);
  }
  state.counters["blocks"] = static_cast<double>(blocks);
  state.counters["points"] = static_cast<double>(UpperBodyPoints().size());
}
BENCHMARK(BM_BuildOccupancyVolume)
    ->Args({10, 1})
    ->Args({10, 2})
    ->Args({5, 1})
    ->Args({5, 2})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh::fusion
