// Point-to-plane ICP on a synthetic room corner with a ball (about 25k points, exact normals): the
// kd-tree build and one full alignment from a 4 degree / 5 cm start.
#include <cmath>
#include <numbers>

#include <benchmark/benchmark.h>

#include "telemesh/registration/icp.hpp"

namespace telemesh::registration {
namespace {

PointCloud Corner(double step) {
  PointCloud c;
  auto add = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& n) {
    c.positions.push_back(p.cast<float>());
    c.normals.push_back(n.normalized().cast<float>());
  };
  for (double a = -1; a <= 1; a += step)
    for (double b = -1; b <= 1; b += step) {
      add({a, b, 0}, {0, 0, 1});
      if (b >= 0) add({a, 1, b + 1}, {0, -1, 0});
      if (a >= 0) add({-1, b, a + 1}, {1, 0, 0});
    }
  for (double th = 0.05; th < std::numbers::pi; th += step / 0.3)
    for (double ph = 0; ph < 2 * std::numbers::pi; ph += step / (0.3 * std::sin(th))) {
      const Eigen::Vector3d n(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph),
                              std::cos(th));
      add(Eigen::Vector3d(0.2, 0.1, 0.3) + 0.3 * n, n);
    }
  return c;
}

void BM_KdTreeBuild(benchmark::State& state) {
  const PointCloud c = Corner(0.015);
  NearestNeighbors nn;
  for (auto _ : state) nn.Build(c.positions);
  state.counters["points"] = static_cast<double>(c.size());
}

void BM_AlignPointToPlane(benchmark::State& state) {
  const Parallel pool(static_cast<int>(state.range(0)));
  const PointCloud target = Corner(0.015);
  NearestNeighbors nn;
  nn.Build(target.positions);
  const Transform3d T = Transform3d::FromAxisAngle(
      Eigen::Vector3d(0.3, -0.5, 1.0), 4.0 * std::numbers::pi / 180, {0.04, -0.03, 0.02});
  PointCloud source = target;
  source.Transform(T.Inverse().cast<float>());
  IcpScratch scratch;
  int iterations = 0;
  for (auto _ : state) {
    const IcpResult r =
        AlignPointToPlane(source, target, nn, Transform3d::Identity(), IcpConfig{}, pool, &scratch);
    iterations = r.iterations;
    benchmark::DoNotOptimize(r.rms_m);
  }
  state.counters["points"] = static_cast<double>(source.size());
  state.counters["icp_iterations"] = iterations;
  state.counters["threads"] = static_cast<double>(state.range(0));
}

BENCHMARK(BM_KdTreeBuild)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AlignPointToPlane)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh::registration
