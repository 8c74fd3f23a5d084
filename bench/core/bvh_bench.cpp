// The triangle BVH: build, exact closest points (the surface metrics' query), thresholded closest
// points, and rays (the Lidar's query), on a dense bumpy sphere alone and inside a room of large
// triangles (a person in a studio: the two shapes the metrics and the simulator see).
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "telemesh/core/bvh.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh {
namespace {

// A sphere of radius ~0.3 m with 2 cm bumps, rings x 2 rings quads (4 rings^2 triangles).
void AddBumpySphere(int rings, TriangleMesh& m) {
  const double pi = 3.14159265358979323846;
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  const int segments = 2 * rings;
  for (int r = 0; r <= rings; ++r) {
    const double theta = pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double phi = 2 * pi * s / segments;
      const double radius = 0.3 + 0.02 * std::sin(7 * theta) * std::cos(5 * phi);
      m.positions.emplace_back(static_cast<float>(radius * std::sin(theta) * std::cos(phi)),
                               static_cast<float>(radius * std::sin(theta) * std::sin(phi)),
                               static_cast<float>(1.0 + radius * std::cos(theta)));
    }
  }
  const auto id = [&](int r, int s) {
    return base + static_cast<std::uint32_t>(r * segments + (s % segments));
  };
  for (int r = 0; r < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      m.triangles.push_back({id(r, s), id(r + 1, s), id(r + 1, s + 1)});
      m.triangles.push_back({id(r, s), id(r + 1, s + 1), id(r, s + 1)});
    }
}

// A 6 x 6 x 3 m room: each wall two large triangles.
void AddRoom(TriangleMesh& m) {
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  for (int i = 0; i < 8; ++i)
    m.positions.emplace_back((i & 1) ? 3.0f : -3.0f, (i & 2) ? 3.0f : -3.0f, (i & 4) ? 3.0f : 0.0f);
  const std::uint32_t quads[6][4] = {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 4, 5, 1},
                                     {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 5, 7, 3}};
  for (const auto& q : quads) {
    m.triangles.push_back({base + q[0], base + q[1], base + q[2]});
    m.triangles.push_back({base + q[0], base + q[2], base + q[3]});
  }
}

TriangleMesh Scene(bool room) {
  TriangleMesh m;
  AddBumpySphere(200, m);  // 160k triangles
  if (room) AddRoom(m);
  return m;
}

// Points within 3 cm of the sphere's surface (a reconstruction scored against it).
std::vector<Eigen::Vector3f> NearSurface(std::size_t n) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_real_distribution<float> u(-0.03f, 0.03f);
  std::vector<Eigen::Vector3f> out(n);
  for (auto& p : out) {
    const Eigen::Vector3f dir = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
    p = Eigen::Vector3f(0, 0, 1) + (0.3f + u(rng)) * dir;
  }
  return out;
}

void BM_BvhBuild(benchmark::State& state) {
  const TriangleMesh mesh = Scene(state.range(0) != 0);
  for (auto _ : state) {
    TriangleBvh bvh(mesh);
    benchmark::DoNotOptimize(bvh.nodes());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(mesh.triangles.size()));
}

void BM_BvhClosest(benchmark::State& state) {
  const TriangleBvh bvh(Scene(state.range(0) != 0));
  const std::vector<Eigen::Vector3f> points = NearSurface(20000);
  for (auto _ : state) {
    float sum = 0;
    for (const Eigen::Vector3f& p : points) sum += bvh.Closest(p).distance;
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(points.size()));
}

void BM_BvhClosestWithin1cm(benchmark::State& state) {
  const TriangleBvh bvh(Scene(state.range(0) != 0));
  const std::vector<Eigen::Vector3f> points = NearSurface(20000);
  for (auto _ : state) {
    float sum = 0;
    for (const Eigen::Vector3f& p : points) sum += bvh.ClosestWithin(p, 0.01f).distance;
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(points.size()));
}

// Rays from a sensor 2 m from the sphere, in every direction (most hit the room when it is there).
void BM_BvhRay(benchmark::State& state) {
  TriangleBvh bvh;
  const TriangleMesh mesh = Scene(state.range(0) != 0);
  bvh.Build(mesh.positions, mesh.triangles);
  std::mt19937 rng(9);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<Eigen::Vector3f> dirs(20000);
  for (std::size_t i = 0; i < dirs.size(); ++i) {
    // Half towards the sphere, half anywhere.
    const Eigen::Vector3f any = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
    dirs[i] =
        i % 2 ? any
              : (Eigen::Vector3f(0, 0, 1) + 0.3f * any - Eigen::Vector3f(2, 0, 1.2f)).normalized();
  }
  const Eigen::Vector3f origin(2, 0, 1.2f);
  for (auto _ : state) {
    float sum = 0;
    for (const Eigen::Vector3f& d : dirs) {
      const RayHit hit = bvh.Intersect(origin, d, 0.0f, 100.0f);
      if (hit.hit()) sum += hit.t;
    }
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(dirs.size()));
}

// Argument: 0 the sphere alone, 1 the sphere in a room.
BENCHMARK(BM_BvhBuild)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BvhClosest)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BvhClosestWithin1cm)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BvhRay)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh
