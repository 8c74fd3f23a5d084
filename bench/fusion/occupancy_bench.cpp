// The occupancy volume (seed 002) from the foreground points of the simulated ZED Mini desk frame
// (about 105K, seed 002 Table I's count; in image order, as the pipeline hands them over), at 1 cm
// and 5 mm. One blur pass runs block by block (the default); two passes run on the dense grid of
// the points' box, for comparison. Volume and scratch are reused across iterations, as per frame.
#include <vector>

#include <benchmark/benchmark.h>

#include "support/desk_studio.hpp"
#include "telemesh/fusion/point_volume.hpp"
#include "telemesh/preprocess/points.hpp"

namespace telemesh::fusion {
namespace {

// The desk frame, its sensor, and its foreground points.
struct DeskFrame {
  FrameSet set;
  SensorCalibration sensor;
  std::vector<Eigen::Vector3f> points;
};

const DeskFrame& Desk() {
  static const DeskFrame desk = [] {
    DeskFrame d;
    testing::DeskCapture capture = testing::RenderDesk(1);
    if (capture.sets.empty()) return d;
    d.set = std::move(capture.sets[0]);
    d.sensor = capture.rig.sensors[0];
    preprocess::PointExtractor extractor(d.sensor);
    PointCloud cloud;
    extractor.Extract(d.set.frames[0], d.sensor.T_rig_depth.cast<float>(),
                      {.foreground_only = true, .normals = false, .colors = false}, Parallel(2),
                      cloud);
    d.points = std::move(cloud.positions);
    return d;
  }();
  return desk;
}

const std::vector<Eigen::Vector3f>& UpperBodyPoints() { return Desk().points; }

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

// The same occupancy straight from the depth image (the capture pipeline's path): the frame's
// mask, the ZED Mini's pinhole (it has no distortion) and a crop box around the points, as the
// pipeline's robust box gives. Argument: voxel (mm).
void BM_OccupancyFromDepth(benchmark::State& state) {
  const DeskFrame& desk = Desk();
  if (desk.points.empty()) {
    state.SkipWithError("the desk studio did not render");
    return;
  }
  const float voxel = static_cast<float>(state.range(0)) * 0.001f;
  TsdfVolume volume({.voxel_m = voxel, .truncation_m = 4 * voxel});
  PointVolumeScratch scratch;
  const Parallel pool(2);
  const RGBDFrame& frame = desk.set.frames[0];
  const OccupancyView view{.depth = &frame.depth,
                           .mask = &frame.mask,
                           .intrinsics = desk.sensor.depth_camera.intrinsics,
                           .T_world_cam = desk.sensor.T_rig_depth};
  CropBox crop{Eigen::Vector3f::Constant(1e9f), Eigen::Vector3f::Constant(-1e9f)};
  for (const Eigen::Vector3f& p : desk.points) {
    crop.lo = crop.lo.cwiseMin(p - Eigen::Vector3f::Constant(0.05f));
    crop.hi = crop.hi.cwiseMax(p + Eigen::Vector3f::Constant(0.05f));
  }
  std::size_t blocks = 0;
  for (auto _ : state) {
    auto written = BuildOccupancyVolume(std::span<const OccupancyView>(&view, 1), {}, volume,
                                        scratch, pool, &crop);
    blocks = written ? written->size() : 0;
    benchmark::DoNotOptimize(blocks);
  }
  state.counters["blocks"] = static_cast<double>(blocks);
  state.counters["points"] = static_cast<double>(scratch.points_used);
}
BENCHMARK(BM_OccupancyFromDepth)->Arg(10)->Arg(5)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh::fusion
