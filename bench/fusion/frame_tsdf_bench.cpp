// Per-frame fusion and meshing of a two-camera frame set (front-back, 512x424 like the Kinect v2 of
// the telepresence studio): a sphere of a person's surface area, the wall behind masked out and
// carving free space. Per-camera TsdfVolume::Integrate + ExtractMesh against FrameTsdf::Fuse +
// ExtractMesh on its own layout.
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>
#include <vector>

#include "support/sphere_view.hpp"
#include "telemesh/fusion/frame_tsdf.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"
#include "telemesh/preprocess/depth_filter.hpp"
#include "telemesh/sim/studio.hpp"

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

// Frame set 6 of the simulated studio of `bench telepresence` (kinect-v2, front-back, wave, noise),
// without lens distortion so the rendered depth is already the ideal pinhole image the pipeline
// fuses, flying pixels removed, and the body index as the mask (the pipeline's segmentation
// differs at the edges).
struct StudioSet {
  FrameSet set;
  Rig rig;
};
const StudioSet& Studio() {
  static const StudioSet studio = [] {
    StudioSet s;
    sim::StudioConfig config;
    config.color = sim::ColorMode::kNone;
    config.distortion = false;
    const Parallel pool(2);
    auto created = sim::Studio::Create(config, pool);
    if (created && (*created)->Render(6, pool, s.set)) s.rig = (*created)->rig();
    // The pipeline's default clean-up: pixels at depth edges, which carry the background's depth
    // into the silhouette, are dropped.
    Image<std::uint16_t> scratch;
    for (RGBDFrame& f : s.set.frames) {
      (void)preprocess::RemoveFlyingPixels(f.depth, {}, scratch, pool);
    }
    return s;
  }();
  return studio;
}

std::vector<fusion::DepthFrameInput> StudioInputs() {
  std::vector<fusion::DepthFrameInput> in;
  for (const RGBDFrame& f : Studio().set.frames) {
    const SensorCalibration& cal = Studio().rig.sensors[f.sensor_id];
    in.push_back({.depth = &f.depth,
                  .intrinsics = cal.depth_camera.intrinsics,
                  .T_world_cam = cal.T_rig_depth,
                  .mask = &f.mask,
                  .carve_masked = true});
  }
  return in;
}

// Args: voxel mm, threads, kernel (as BM_FrameFuse).
void BM_StudioFuse(benchmark::State& state) {
  fusion::FrameTsdf volume(Config(state.range(0)));
  volume.set_kernel(state.range(2) != 0 ? fusion::FrameTsdfKernel::kAvx2
                                        : fusion::FrameTsdfKernel::kSse2);
  const Parallel pool(static_cast<int>(state.range(1)));
  const auto in = StudioInputs();
  if (in.empty()) state.SkipWithError("the studio did not render");
  for (auto _ : state) benchmark::DoNotOptimize(volume.Fuse(in, pool).has_value());
  state.counters["blocks"] = static_cast<double>(volume.num_blocks());
  state.counters["avx2"] = volume.kernel() == fusion::FrameTsdfKernel::kAvx2 ? 1 : 0;
}
BENCHMARK(BM_StudioFuse)->ArgsProduct({{10, 5}, {1, 2}, {0, 1}})->Unit(benchmark::kMillisecond);

void BM_StudioMesh(benchmark::State& state) {
  fusion::FrameTsdf volume(Config(state.range(0)));
  const Parallel pool(static_cast<int>(state.range(1)));
  const auto in = StudioInputs();
  if (in.empty()) state.SkipWithError("the studio did not render");
  (void)volume.Fuse(in, pool);
  meshing::ExtractScratch scratch;
  TriangleMesh mesh;
  for (auto _ : state) meshing::ExtractMesh(volume, pool, NoExtras(), scratch, mesh);
  state.counters["triangles"] = static_cast<double>(mesh.num_triangles());
}
BENCHMARK(BM_StudioMesh)->ArgsProduct({{10, 5}, {1, 2}})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh
