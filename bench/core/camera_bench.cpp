// Back-projection of a full depth frame: through the camera model per pixel, and through the ray
// table.
#include <benchmark/benchmark.h>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh {
namespace {

CameraModel Kinect() {
  CameraModel cam;
  cam.intrinsics = {512, 424, 365.456, 365.456, 254.878, 205.395};
  cam.distortion = {0.0905474, -0.26819, 0, 0, 0.0950862, 0, 0, 0};
  return cam;
}

DepthImage FlatDepth() {
  DepthImage d{Image<std::uint16_t>(512, 424, 2000), 1000.0f};
  return d;
}

void BM_UnprojectPerPixelModel(benchmark::State& state) {
  const CameraModel cam = Kinect();
  const DepthImage depth = FlatDepth();
  PointCloud cloud;
  cloud.positions.reserve(depth.raw.size());
  for (auto _ : state) {
    cloud.Clear();
    for (int v = 0; v < 424; ++v)
      for (int u = 0; u < 512; ++u)
        cloud.positions.push_back(cam.Unproject({u, v}, depth.MetresAt(u, v)).cast<float>());
    benchmark::DoNotOptimize(cloud.positions.data());
  }
  state.SetItemsProcessed(state.iterations() * 512 * 424);
}
BENCHMARK(BM_UnprojectPerPixelModel)->Unit(benchmark::kMillisecond);

void BM_UnprojectRayTable(benchmark::State& state) {
  const CameraModel cam = Kinect();
  const auto rays = BuildRayTable(cam);
  const DepthImage depth = FlatDepth();
  PointCloud cloud;
  cloud.positions.reserve(depth.raw.size());
  for (auto _ : state) {
    cloud.Clear();
    const std::uint16_t* d = depth.raw.data();
    const float inv = 1.0f / depth.units_per_m;
    for (std::size_t i = 0; i < rays.size(); ++i) {
      const float z = static_cast<float>(d[i]) * inv;
      if (z > 0) cloud.positions.emplace_back(rays[i].x() * z, rays[i].y() * z, z);
    }
    benchmark::DoNotOptimize(cloud.positions.data());
  }
  state.SetItemsProcessed(state.iterations() * 512 * 424);
}
BENCHMARK(BM_UnprojectRayTable)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh
