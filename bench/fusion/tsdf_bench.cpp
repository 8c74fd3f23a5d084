// TSDF integration and marching cubes on a synthetic 640x480 frame of a sphere in front of a wall.
#include <benchmark/benchmark.h>

#include <cmath>

#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh {
namespace {

const PinholeIntrinsics kIntrinsics = PinholeIntrinsics::FromFov(640, 480, 62.0, 48.6);

DepthImage Scene() {
  const PinholeIntrinsics& k = kIntrinsics;
  DepthImage d{Image<std::uint16_t>(k.width, k.height, 0), 1000.0f};
  const Eigen::Vector3d c(0.1, 0.0, 1.5);
  const double r = 0.4;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d ray((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
      double z = 2.5;  // the wall
      const double a = ray.squaredNorm(), b = -2 * ray.dot(c), cc = c.squaredNorm() - r * r;
      const double disc = b * b - 4 * a * cc;
      if (disc >= 0) z = std::min(z, (-b - std::sqrt(disc)) / (2 * a));
      d.raw(u, v) = static_cast<std::uint16_t>(std::lround(z * 1000));
    }
  return d;
}

void BM_Integrate(benchmark::State& state) {
  const float voxel = static_cast<float>(state.range(0)) * 1e-3f;
  const int threads = static_cast<int>(state.range(1));
  const DepthImage depth = Scene();
  fusion::TsdfConfig cfg;
  cfg.voxel_m = voxel;
  cfg.truncation_m = 4 * voxel;
  fusion::TsdfVolume volume(cfg);
  const Parallel pool(threads);
  const fusion::DepthFrameInput frame{&depth, nullptr, kIntrinsics, Transform3d::Identity(),
                                      nullptr};
  (void)volume.Integrate(frame,
                         pool);  // allocate the blocks once: the steady state re-integrates them
  for (auto _ : state) benchmark::DoNotOptimize(volume.Integrate(frame, pool).size());
  state.counters["blocks"] = static_cast<double>(volume.num_blocks());
}
BENCHMARK(BM_Integrate)
    ->Args({10, 1})
    ->Args({10, 2})
    ->Args({5, 1})
    ->Args({5, 2})
    ->Unit(benchmark::kMillisecond);

void BM_ExtractMesh(benchmark::State& state) {
  const float voxel = static_cast<float>(state.range(0)) * 1e-3f;
  const DepthImage depth = Scene();
  fusion::TsdfConfig cfg;
  cfg.voxel_m = voxel;
  cfg.truncation_m = 4 * voxel;
  fusion::TsdfVolume volume(cfg);
  const Parallel pool(static_cast<int>(state.range(1)));
  (void)volume.Integrate({&depth, nullptr, kIntrinsics, Transform3d::Identity(), nullptr}, pool);
  // Per-frame use keeps one scratch and one output mesh: after the first frame nothing is
  // allocated.
  meshing::ExtractScratch scratch;
  TriangleMesh mesh;
  for (auto _ : state) meshing::ExtractMesh(volume, pool, {}, {}, scratch, mesh);
  state.counters["triangles"] = static_cast<double>(mesh.num_triangles());
}
BENCHMARK(BM_ExtractMesh)->Args({10, 2})->Args({5, 2})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh
