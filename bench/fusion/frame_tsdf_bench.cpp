// Per-frame fusion and meshing of a two-camera frame set (front-back, 512x424 like the Kinect v2 of
// the telepresence studio): a sphere of a person's surface area, the wall behind masked out and
// carving free space. Per-camera TsdfVolume::Integrate + ExtractMesh against FrameTsdf::Fuse +
// ExtractMesh on its own layout.
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>

#include "support/sphere_view.hpp"
#include "telemesh/fusion/frame_tsdf.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh {
namespace {

const PinholeIntrinsics kIntrinsics = testing::KinectV2Depth();

using Camera = testing::SphereView;
Camera Render(double eye_z, const Eigen::Vector3d& centre, double r) {
  return testing::RenderSphereView(kIntrinsics, eye_z, centre, r);
}

const std::array<Camera, 2>& Cameras() {
  static const std::array<Camera, 2> cams = {Render(-2.2, {0.05, 0.0, 0.1}, 0.4),
                                             Render(2.2, {0.05, 0.0, 0.1}, 0.4)};
  return cams;
}

fusion::TsdfConfig Config(std::int64_t voxel_mm) {
  fusion::TsdfConfig cfg;
  cfg.voxel_m = static_cast<float>(voxel_mm) * 1e-3f;
  cfg.truncation_m = 4 * cfg.voxel_m;
  cfg.weighting = fusion::TsdfWeighting::kDepthNoise;
  return cfg;
}

std::array<fusion::DepthFrameInput, 2> Inputs() {
  std::array<fusion::DepthFrameInput, 2> in{};
  for (std::size_t c = 0; c < 2; ++c) {
    in[c] = {.depth = &Cameras()[c].depth,
             .intrinsics = kIntrinsics,
             .T_world_cam = Cameras()[c].T_world_cam,
             .mask = &Cameras()[c].mask,
             .carve_masked = true};
  }
  return in;
}

meshing::MarchingCubesConfig NoExtras() {
  meshing::MarchingCubesConfig mc;
  mc.colors = false;
  mc.normals = false;
  return mc;
}

// What CapturePipeline did before FrameTsdf: clear, integrate camera by camera.
void BM_PerCameraFuse(benchmark::State& state) {
  fusion::TsdfVolume volume(Config(state.range(0)));
  const Parallel pool(static_cast<int>(state.range(1)));
  const auto in = Inputs();
  for (auto _ : state) {
    volume.Clear();
    for (const auto& f : in) benchmark::DoNotOptimize(volume.Integrate(f, pool).size());
  }
  state.counters["blocks"] = static_cast<double>(volume.num_blocks());
}
BENCHMARK(BM_PerCameraFuse)->Args({10, 2})->Args({5, 2})->Unit(benchmark::kMillisecond);

void BM_PerCameraMesh(benchmark::State& state) {
  fusion::TsdfVolume volume(Config(state.range(0)));
  const Parallel pool(static_cast<int>(state.range(1)));
  for (const auto& f : Inputs()) (void)volume.Integrate(f, pool);
  meshing::ExtractScratch scratch;
  TriangleMesh mesh;
  for (auto _ : state) meshing::ExtractMesh(volume, pool, {}, NoExtras(), scratch, mesh);
  state.counters["triangles"] = static_cast<double>(mesh.num_triangles());
}
BENCHMARK(BM_PerCameraMesh)->Args({10, 2})->Args({5, 2})->Unit(benchmark::kMillisecond);

// Args: voxel mm, threads, kernel (0 SSE2, 1 AVX2; AVX2 falls back to SSE2 on a CPU without it,
// the "avx2" counter says which ran).
void BM_FrameFuse(benchmark::State& state) {
  fusion::FrameTsdf volume(Config(state.range(0)));
  volume.set_kernel(state.range(2) != 0 ? fusion::FrameTsdfKernel::kAvx2
                                        : fusion::FrameTsdfKernel::kSse2);
  const Parallel pool(static_cast<int>(state.range(1)));
  const auto in = Inputs();
  for (auto _ : state) benchmark::DoNotOptimize(volume.Fuse(in, pool).has_value());
  state.counters["blocks"] = static_cast<double>(volume.num_blocks());
  state.counters["avx2"] = volume.kernel() == fusion::FrameTsdfKernel::kAvx2 ? 1 : 0;
}
BENCHMARK(BM_FrameFuse)
    ->ArgsProduct({{10}, {1, 2}, {0, 1}})
    ->Args({5, 2, 0})
    ->Args({5, 2, 1})
    ->Unit(benchmark::kMillisecond);

void BM_FrameMesh(benchmark::State& state) {
  fusion::FrameTsdf volume(Config(state.range(0)));
  const Parallel pool(static_cast<int>(state.range(1)));
  (void)volume.Fuse(Inputs(), pool);
  meshing::ExtractScratch scratch;
  TriangleMesh mesh;
  for (auto _ : state) meshing::ExtractMesh(volume, pool, NoExtras(), scratch, mesh);
  state.counters["triangles"] = static_cast<double>(mesh.num_triangles());
}
BENCHMARK(BM_FrameMesh)->Args({10, 1})->Args({10, 2})->Args({5, 2})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh

namespace telemesh {
namespace {
// As CapturePipeline does: a fresh output mesh per frame set (the caller keeps the last one).
void BM_FrameMeshFresh(benchmark::State& state) {
  fusion::FrameTsdf volume(Config(state.range(0)));
  const Parallel pool(static_cast<int>(state.range(1)));
  (void)volume.Fuse(Inputs(), pool);
  meshing::ExtractScratch scratch;
  std::size_t triangles = 0;
  for (auto _ : state) {
    TriangleMesh mesh;
    meshing::ExtractMesh(volume, pool, NoExtras(), scratch, mesh);
    triangles = mesh.num_triangles();
  }
  state.counters["triangles"] = static_cast<double>(triangles);
}
BENCHMARK(BM_FrameMeshFresh)->Args({10, 2})->Args({5, 2})->Unit(benchmark::kMillisecond);
}  // namespace
}  // namespace telemesh
