// Lossless depth codecs on a real sequence: 16-bit PNG (zlib levels 1 and 6) against .depth.zst
// (zstd levels 1 and 3, with and without the median predictor) on 7-Scenes red kitchen frames.
// Counters: bytes per frame and the ratio to raw 16-bit; time per frame for encode and decode.
// Skips without ../shared/data.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <filesystem>

#include <fmt/format.h>

#include "telemesh/io/depth_zstd.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace {
namespace fs = std::filesystem;

const std::vector<Image<std::uint16_t>>& Frames() {
  static const std::vector<Image<std::uint16_t>> frames = [] {
    std::vector<Image<std::uint16_t>> out;
    fs::path root = fs::path(TELEMESH_SOURCE_DIR) / ".." / "shared" / "data";
    if (const char* env = std::getenv("TELEMESH_DATA"); env && *env) root = env;
    for (int i = 0; i < 500; i += 25) {
      auto d = ReadDepthPng(root / "7scenes_redkitchen_tsdf500" /
                            fmt::format("frame-{:06d}.depth.png", i));
      if (d) out.push_back(std::move(*d));
    }
    return out;
  }();
  return frames;
}

// range(0): 0 = PNG, 1 = zstd plain, 2 = zstd predicted; range(1): level.
Expected<std::vector<std::uint8_t>> Encode(const Image<std::uint16_t>& d, std::int64_t codec,
                                           std::int64_t level) {
  if (codec == 0) return EncodePng(d.view(), static_cast<int>(level));
  DepthZstdOptions o;
  o.level = static_cast<int>(level);
  o.predict = codec == 2;
  return EncodeDepthZstd(d.view(), 1000.0f, o);
}

void Label(benchmark::State& state) {
  static const char* names[] = {"png", "zstd", "zstd+predict"};
  state.SetLabel(fmt::format("{} level {}", names[state.range(0)], state.range(1)));
}

void BM_DepthEncode(benchmark::State& state) {
  const auto& frames = Frames();
  if (frames.empty()) {
    state.SkipWithError("7scenes_redkitchen_tsdf500 not found (../shared/data or TELEMESH_DATA)");
    return;
  }
  std::size_t i = 0, bytes = 0, raw = 0, n = 0;
  for (auto _ : state) {
    const auto& d = frames[i++ % frames.size()];
    auto b = Encode(d, state.range(0), state.range(1));
    bytes += b->size();
    raw += d.size() * 2;
    ++n;
    benchmark::DoNotOptimize(b);
  }
  state.counters["bytes_per_frame"] = static_cast<double>(bytes) / static_cast<double>(n);
  state.counters["ratio_to_raw"] = static_cast<double>(bytes) / static_cast<double>(raw);
  state.SetBytesProcessed(static_cast<std::int64_t>(raw));
  Label(state);
}

void BM_DepthDecode(benchmark::State& state) {
  const auto& frames = Frames();
  if (frames.empty()) {
    state.SkipWithError("7scenes_redkitchen_tsdf500 not found (../shared/data or TELEMESH_DATA)");
    return;
  }
  std::vector<std::vector<std::uint8_t>> encoded;
  for (const auto& d : frames) encoded.push_back(*Encode(d, state.range(0), state.range(1)));
  Image<std::uint16_t> out;
  std::vector<std::uint8_t> scratch;
  std::size_t i = 0, raw = 0;
  for (auto _ : state) {
    const auto& b = encoded[i++ % encoded.size()];
    if (state.range(0) == 0) {
      benchmark::DoNotOptimize(DecodePngGray16Into(b, out));
    } else {
      benchmark::DoNotOptimize(DecodeDepthZstdInto(b, out, scratch));
    }
    raw += out.size() * 2;
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(raw));
  Label(state);
}

void Codecs(benchmark::internal::Benchmark* b) {
  b->Args({0, 1})->Args({0, 6})->Args({1, 3})->Args({2, 1})->Args({2, 3})->Unit(
      benchmark::kMillisecond);
}
BENCHMARK(BM_DepthEncode)->Apply(Codecs);
BENCHMARK(BM_DepthDecode)->Apply(Codecs);

}  // namespace
}  // namespace telemesh::io
