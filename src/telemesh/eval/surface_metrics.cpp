#include "telemesh/eval/surface_metrics.hpp"

#include <algorithm>
#include <random>

namespace telemesh::eval {
namespace {

struct Stats {
  double mean = 0, median = 0, p90 = 0;
};

Stats Summarize(std::span<const float> d) {
  Stats s;
  if (d.empty()) return s;
  std::vector<float> sorted(d.begin(), d.end());
  double sum = 0;
  for (float v : sorted) sum += v;
  s.mean = sum / static_cast<double>(sorted.size());
  auto nth = [&](double q) {
    const auto k = static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1));
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(k), sorted.end());
    return static_cast<double>(sorted[k]);
  };
  s.median = nth(0.5);
  s.p90 = nth(0.9);
  return s;
}

double FractionWithin(std::span<const float> d, double t) {
  if (d.empty()) return 0;
  std::size_t n = 0;
  for (float v : d) n += static_cast<double>(v) <= t ? 1 : 0;
  return static_cast<double>(n) / static_cast<double>(d.size());
}

}  // namespace

PointCloud SampleSurface(const TriangleMesh& mesh, std::size_t n, std::uint64_t seed) {
  PointCloud out;
  std::vector<double> cumulative(mesh.triangles.size());
  double total = 0;
  for (std::size_t i = 0; i < mesh.triangles.size(); ++i) {
    const Triangle& t = mesh.triangles[i];
    const Eigen::Vector3d a = mesh.positions[t[0]].cast<double>();
    total += 0.5 * (mesh.positions[t[1]].cast<double>() - a)
                       .cross(mesh.positions[t[2]].cast<double>() - a)
                       .norm();
    cumulative[i] = total;
  }
  if (!(total > 0)) return out;
  out.positions.reserve(n);
  out.normals.reserve(n);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (std::size_t k = 0; k < n; ++k) {
    const double r = u01(rng) * total;
    std::size_t i = static_cast<std::size_t>(
        std::lower_bound(cumulative.begin(), cumulative.end(), r) - cumulative.begin());
    i = std::min(i, cumulative.size() - 1);
    const Triangle& t = mesh.triangles[i];
    // Uniform barycentric sample: reflect (u, v) back into the triangle when u + v > 1.
    double su = u01(rng), sv = u01(rng);
    if (su + sv > 1) {
      su = 1 - su;
      sv = 1 - sv;
    }
    const Eigen::Vector3f& a = mesh.positions[t[0]];
    const Eigen::Vector3f ab = mesh.positions[t[1]] - a, ac = mesh.positions[t[2]] - a;
    out.positions.push_back(a + static_cast<float>(su) * ab + static_cast<float>(sv) * ac);
    out.normals.push_back(ab.cross(ac).normalized());
  }
  return out;
}

std::vector<float> DistancesToSurface(std::span<const Eigen::Vector3f> points,
                                      const TriangleBvh& bvh, const Parallel& pool) {
  std::vector<float> d(points.size());
  pool.For(0, static_cast<std::int64_t>(points.size()), 1024, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      d[static_cast<std::size_t>(i)] = bvh.Closest(points[static_cast<std::size_t>(i)]).distance;
    }
  });
  return d;
}

SurfaceMetrics MetricsFromDistances(std::span<const float> pred_to_ref,
                                    std::span<const float> ref_to_pred,
                                    std::span<const double> thresholds_m) {
  SurfaceMetrics m;
  const Stats acc = Summarize(pred_to_ref), comp = Summarize(ref_to_pred);
  m.accuracy_mean_m = acc.mean;
  m.accuracy_median_m = acc.median;
  m.accuracy_p90_m = acc.p90;
  m.completeness_mean_m = comp.mean;
  m.completeness_median_m = comp.median;
  m.completeness_p90_m = comp.p90;
  m.chamfer_m = 0.5 * (acc.mean + comp.mean);
  m.prediction_samples = pred_to_ref.size();
  m.reference_samples = ref_to_pred.size();
  for (double t : thresholds_m) {
    ThresholdScores s;
    s.threshold_m = t;
    s.precision = FractionWithin(pred_to_ref, t);
    s.recall = FractionWithin(ref_to_pred, t);
    s.fscore =
        s.precision + s.recall > 0 ? 2 * s.precision * s.recall / (s.precision + s.recall) : 0;
    m.scores.push_back(s);
  }
  return m;
}

SurfaceMetrics CompareMeshes(const TriangleMesh& prediction, const TriangleMesh& reference,
                             const SurfaceMetricsConfig& config, const Parallel& pool) {
  const TriangleBvh pred_bvh(prediction), ref_bvh(reference);
  // Different seeds for the two meshes, so identical meshes do not get identical sample positions.
  const PointCloud pred_samples = SampleSurface(prediction, config.samples, config.seed);
  const PointCloud ref_samples = SampleSurface(reference, config.samples, config.seed + 1);
  const std::vector<float> p2r = DistancesToSurface(pred_samples.positions, ref_bvh, pool);
  const std::vector<float> r2p = DistancesToSurface(ref_samples.positions, pred_bvh, pool);
  return MetricsFromDistances(p2r, r2p, config.thresholds_m);
}

}  // namespace telemesh::eval
