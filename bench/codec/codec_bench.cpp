// The mesh frame codec on one simulated studio frame set (kinect-v2 front/back, colour 1920x1080,
// noise on, tsdf at 5 mm and 1 cm): BM_GeometryEncode / BM_GeometryDecode per backend with vertex
// colours (as `--texture vertex` sends them), meshopt also without the vertex-cache/fetch reorder
// and with zstd on top; BM_ViewsFrame* the views appearance (source cameras + JPEG crops, q75).
// Buffers are reused across iterations as a live sender and viewer reuse them. Counter `bytes` is
// the encoded size.
#include <benchmark/benchmark.h>

#include <memory>

#include "telemesh/codec/frame.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::codec {
namespace {

struct StudioFrame {
  TriangleMesh vertex_mesh;  // vertex colours
  pipeline::CaptureResult views;
  std::vector<TextureRegion> regions;
};

std::unique_ptr<StudioFrame> MakeFrame(float voxel_m) {
  const Parallel pool(2);
  auto studio = sim::Studio::Create({}, pool);
  if (!studio) return nullptr;
  FrameSet set;
  if (!(*studio)->Render(30, pool, set)) return nullptr;
  const Rig& rig = (*studio)->rig();
  auto f = std::make_unique<StudioFrame>();
  pipeline::CaptureConfig config;
  config.voxel_m = voxel_m;
  config.texture.mode = texture::TextureMode::kVertex;
  f->vertex_mesh = pipeline::CapturePipeline(rig, config).Process(set, pool).mesh;
  config.texture.mode = texture::TextureMode::kViews;
  f->views = pipeline::CapturePipeline(rig, config).Process(set, pool);
  std::vector<PinholeIntrinsics> sizes;
  for (const SensorCalibration& s : rig.sensors) sizes.push_back(s.color_camera.intrinsics);
  const texture::TileLayout layout = texture::MakeTileLayout(sizes);
  for (const texture::TextureCrop& c : f->views.texturing.views.crops) {
    if (c.rect.empty()) continue;
    f->regions.push_back({c.camera, (c.camera % layout.columns) * layout.tile_width + c.rect.x0,
                          (c.camera / layout.columns) * layout.tile_height + c.rect.y0,
                          c.rect.width(), c.rect.height()});
  }
  return f;
}

const StudioFrame* Frame(int voxel_mm) {
  static const std::unique_ptr<StudioFrame> f10 = MakeFrame(0.01f), f5 = MakeFrame(0.005f);
  return voxel_mm == 10 ? f10.get() : f5.get();
}

// range(0): backend; range(1): voxel mm; range(2): 0 plain, 1 meshopt without reorder, 2 zstd 3.
FrameConfig Config(const benchmark::State& state) {
  FrameConfig c;
  c.geometry.backend = static_cast<GeometryBackend>(state.range(0));
  c.geometry.reorder = state.range(2) != 1;
  c.geometry.zstd_level = state.range(2) == 2 ? 3 : 0;
  return c;
}

void BM_GeometryEncode(benchmark::State& state) {
  const StudioFrame* f = Frame(static_cast<int>(state.range(1)));
  if (f == nullptr || f->vertex_mesh.empty()) {
    state.SkipWithError("the studio did not render");
    return;
  }
  const FrameConfig config = Config(state);
  FrameEncoder enc;
  std::vector<std::uint8_t> out;
  std::size_t bytes = 0;
  for (auto _ : state) {
    auto sizes = enc.Encode(f->vertex_mesh, {}, {}, config, out);
    if (!sizes) {
      state.SkipWithError(sizes.error().message.c_str());
      return;
    }
    bytes = sizes->total();
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["bytes"] = static_cast<double>(bytes);
  state.counters["triangles"] = static_cast<double>(f->vertex_mesh.num_triangles());
  state.SetLabel(std::string(GeometryBackendName(config.geometry.backend)));
}

void BM_GeometryDecode(benchmark::State& state) {
  const StudioFrame* f = Frame(static_cast<int>(state.range(1)));
  if (f == nullptr || f->vertex_mesh.empty()) {
    state.SkipWithError("the studio did not render");
    return;
  }
  const FrameConfig config = Config(state);
  FrameEncoder enc;
  std::vector<std::uint8_t> payload;
  if (!enc.Encode(f->vertex_mesh, {}, {}, config, payload)) {
    state.SkipWithError("encoding failed");
    return;
  }
  FrameDecoder dec;
  DecodedFrame got;
  for (auto _ : state) {
    if (!dec.Decode(payload, got, {}, /*allow_draco=*/true)) {
      state.SkipWithError("decoding failed");
      return;
    }
    benchmark::DoNotOptimize(got.mesh.positions.data());
  }
  state.counters["bytes"] = static_cast<double>(payload.size());
  state.SetLabel(std::string(GeometryBackendName(config.geometry.backend)));
}

void BM_ViewsFrameEncode(benchmark::State& state) {
  const StudioFrame* f = Frame(static_cast<int>(state.range(0)));
  if (f == nullptr || f->views.mesh.empty()) {
    state.SkipWithError("the studio did not render");
    return;
  }
  FrameConfig config;
  config.appearance = Appearance::kViews;
  FrameEncoder enc;
  std::vector<std::uint8_t> out;
  FrameSizes sizes;
  for (auto _ : state) {
    auto s = enc.Encode(f->views.mesh, f->views.texture.view(), f->regions, config, out);
    if (!s) {
      state.SkipWithError(s.error().message.c_str());
      return;
    }
    sizes = *s;
  }
  state.counters["bytes"] = static_cast<double>(sizes.total());
  state.counters["geometry"] = static_cast<double>(sizes.geometry);
  state.counters["appearance"] = static_cast<double>(sizes.appearance);
}

void BM_ViewsFrameDecode(benchmark::State& state) {
  const StudioFrame* f = Frame(static_cast<int>(state.range(0)));
  if (f == nullptr || f->views.mesh.empty()) {
    state.SkipWithError("the studio did not render");
    return;
  }
  FrameConfig config;
  config.appearance = Appearance::kViews;
  FrameEncoder enc;
  std::vector<std::uint8_t> payload;
  if (!enc.Encode(f->views.mesh, f->views.texture.view(), f->regions, config, payload)) {
    state.SkipWithError("encoding failed");
    return;
  }
  FrameDecoder dec;
  DecodedFrame got;
  for (auto _ : state) {
    if (!dec.Decode(payload, got)) {
      state.SkipWithError("decoding failed");
      return;
    }
    benchmark::DoNotOptimize(got.texture.data());
  }
  state.counters["bytes"] = static_cast<double>(payload.size());
}

void GeometryArgs(benchmark::internal::Benchmark* b) {
  for (int mm : {5, 10}) {
    for (int backend = 1; backend <= 4; ++backend) {
      if (!GeometryBackendAvailable(static_cast<GeometryBackend>(backend))) continue;
      b->Args({backend, mm, 0});
    }
    b->Args({1, mm, 1});
    b->Args({1, mm, 2});
  }
  b->ArgNames({"backend", "mm", "variant"})->Unit(benchmark::kMillisecond);
}

BENCHMARK(BM_GeometryEncode)->Apply(GeometryArgs);
BENCHMARK(BM_GeometryDecode)->Apply(GeometryArgs);
BENCHMARK(BM_ViewsFrameEncode)->Arg(5)->Arg(10)->ArgName("mm")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ViewsFrameDecode)->Arg(5)->Arg(10)->ArgName("mm")->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh::codec
