// The views texture step on one simulated studio frame set (kinect-v2 front-back, colour
// 1920x1080, noise on, tsdf at 1 cm and 5 mm): the pipeline makes the untextured mesh and the
// cameras' cleaned depth once, then each iteration textures a copy of that mesh with buffers
// reused as the pipeline reuses them (the copy is outside the timing). BM_TextureFromViews is the
// best-view step alone, BM_ApplyTexture adds the per-camera gains as `--texture views` runs it.
#include <benchmark/benchmark.h>

#include <memory>

#include "telemesh/pipeline/capture.hpp"
#include "telemesh/pipeline/internal/capture_access.hpp"
#include "telemesh/sim/studio.hpp"
#include "telemesh/texture/texture.hpp"

namespace telemesh::texture {
namespace {

struct StudioFrame {
  Rig rig;
  FrameSet set;
  TriangleMesh mesh;              // untextured, with normals
  std::vector<DepthImage> depth;  // each camera's cleaned, undistorted depth
  std::vector<ColorView> views;   // as the pipeline builds them
  TileLayout layout;
};

std::unique_ptr<StudioFrame> MakeFrame(float voxel_m) {
  const Parallel pool(2);
  auto studio = sim::Studio::Create({}, pool);
  if (!studio) return nullptr;
  auto f = std::make_unique<StudioFrame>();
  f->rig = (*studio)->rig();
  if (!(*studio)->Render(30, pool, f->set)) return nullptr;
  pipeline::CaptureConfig config;
  config.voxel_m = voxel_m;
  config.texture.mode = TextureMode::kNone;
  pipeline::CapturePipeline pipe(f->rig, config);
  f->mesh = pipe.Process(f->set, pool).mesh;
  f->depth.resize(f->rig.size());
  std::vector<PinholeIntrinsics> tiles;
  for (const RGBDFrame& frame : f->set.frames) {
    const SensorCalibration& cal = f->rig.sensors[frame.sensor_id];
    const pipeline::internal::CameraInput in = pipeline::internal::LastInput(pipe, frame.sensor_id);
    f->depth[frame.sensor_id] = in.depth;
    f->views.push_back({.color = &frame.color,
                        .color_camera = &cal.color_camera,
                        .T_world_color = cal.T_rig_depth * cal.T_color_depth.Inverse(),
                        .depth = &f->depth[frame.sensor_id],
                        .depth_intrinsics = in.intrinsics,
                        .T_world_depth = cal.T_rig_depth,
                        .camera_index = static_cast<std::uint8_t>(frame.sensor_id)});
  }
  for (const SensorCalibration& s : f->rig.sensors) tiles.push_back(s.color_camera.intrinsics);
  f->layout = MakeTileLayout(tiles);
  return f;
}

const StudioFrame* Frame(int voxel_mm) {
  static const std::unique_ptr<StudioFrame> f10 = MakeFrame(0.01f), f5 = MakeFrame(0.005f);
  return voxel_mm == 10 ? f10.get() : f5.get();
}

void Report(benchmark::State& state, const StudioFrame& f, const TriangleMesh& mesh) {
  state.counters["vertices_in"] = static_cast<double>(f.mesh.num_vertices());
  state.counters["triangles"] = static_cast<double>(f.mesh.num_triangles());
  state.counters["vertices_out"] = static_cast<double>(mesh.num_vertices());
}

void BM_TextureFromViews(benchmark::State& state) {
  const StudioFrame* f = Frame(static_cast<int>(state.range(0)));
  if (f == nullptr || f->mesh.empty()) {
    state.SkipWithError("the studio did not render");
    return;
  }
  const Parallel pool(static_cast<int>(state.range(1)));
  TextureScratch scratch;
  ColorImage texture;
  TriangleMesh mesh;
  for (auto _ : state) {
    state.PauseTiming();
    mesh = f->mesh;
    state.ResumeTiming();
    TextureFromViews(mesh, f->views, f->layout, {}, pool, texture, scratch.views);
    benchmark::DoNotOptimize(texture.data());
  }
  Report(state, *f, mesh);
}

void BM_ApplyTexture(benchmark::State& state) {
  const StudioFrame* f = Frame(static_cast<int>(state.range(0)));
  if (f == nullptr || f->mesh.empty()) {
    state.SkipWithError("the studio did not render");
    return;
  }
  const Parallel pool(static_cast<int>(state.range(1)));
  TextureConfig config;
  config.mode = TextureMode::kViews;
  TextureScratch scratch;
  ColorImage texture;
  TriangleMesh mesh;
  for (auto _ : state) {
    state.PauseTiming();
    mesh = f->mesh;
    state.ResumeTiming();
    const TextureResult r =
        ApplyTexture(mesh, f->views, config, {}, f->layout, pool, texture, scratch);
    benchmark::DoNotOptimize(r.gains.data());
  }
  Report(state, *f, mesh);
}

// Arguments: voxel (mm), threads.
BENCHMARK(BM_TextureFromViews)
    ->Args({10, 1})
    ->Args({10, 2})
    ->Args({5, 1})
    ->Args({5, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_ApplyTexture)
    ->Args({10, 1})
    ->Args({10, 2})
    ->Args({5, 1})
    ->Args({5, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace telemesh::texture
