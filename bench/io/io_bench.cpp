// Decoder throughput on synthetic data written by our own writers: 640x480 depth PNG, PCD (binary
// and LZF binary_compressed, organized 640x480 with colour) and binary PLY.
#include <benchmark/benchmark.h>

#include <cmath>

#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/ply.hpp"

namespace telemesh::io {
namespace {

Image<std::uint16_t> DepthRamp() {
  Image<std::uint16_t> d(640, 480);
  for (int y = 0; y < 480; ++y)
    for (int x = 0; x < 640; ++x)
      d(x, y) = static_cast<std::uint16_t>(800 + 3 * x + 2 * y + ((x * y) % 7));
  return d;
}

PcdCloud OrganizedCloud() {
  PcdCloud p;
  p.width = 640;
  p.height = 480;
  for (int y = 0; y < 480; ++y) {
    for (int x = 0; x < 640; ++x) {
      const float z = 1.0f + 0.001f * static_cast<float>((x + y) % 500);
      p.cloud.positions.emplace_back((static_cast<float>(x) - 319.5f) * z / 525.0f,
                                     (static_cast<float>(y) - 239.5f) * z / 525.0f, z);
      p.cloud.colors.push_back({static_cast<std::uint8_t>(x), static_cast<std::uint8_t>(y), 128});
    }
  }
  return p;
}

void BM_DecodeDepthPng(benchmark::State& state) {
  const auto bytes = *EncodePng(DepthRamp().view(), static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(DecodePngGray16(bytes));
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * 640 * 480 * 2);
}
BENCHMARK(BM_DecodeDepthPng)->Arg(1)->Arg(6)->Unit(benchmark::kMillisecond);

void BM_DecodePcd(benchmark::State& state) {
  const auto enc = static_cast<PcdEncoding>(state.range(0));
  const auto bytes = *EncodePcd(OrganizedCloud(), enc);
  for (auto _ : state) benchmark::DoNotOptimize(DecodePcd(bytes));
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * 640 * 480);
}
BENCHMARK(BM_DecodePcd)
    ->Arg(static_cast<int>(PcdEncoding::kBinary))
    ->Arg(static_cast<int>(PcdEncoding::kBinaryCompressed))
    ->Unit(benchmark::kMillisecond);

void BM_DecodePly(benchmark::State& state) {
  const auto bytes = *EncodePly(OrganizedCloud().cloud);
  for (auto _ : state) benchmark::DoNotOptimize(DecodePly(bytes));
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * 640 * 480);
}
BENCHMARK(BM_DecodePly)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh::io
