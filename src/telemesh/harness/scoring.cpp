#include "telemesh/harness/scoring.hpp"

namespace telemesh::harness {

void ScoreSum::Add(const TriangleMesh& mesh, const TriangleMesh& truth, const TriangleMesh& visible,
                   const Parallel& pool) {
  ++n;
  if (mesh.empty() || mesh.triangles.empty()) return;
  const eval::SurfaceMetricsConfig mc{.samples = 100000, .seed = 1, .thresholds_m = {0.005, 0.01}};
  const auto a = eval::CompareMeshes(mesh, truth, mc, pool);
  const auto v = eval::CompareMeshes(mesh, visible, mc, pool);
  all.accuracy_mean_m += a.accuracy_mean_m;
  all.accuracy_median_m += a.accuracy_median_m;
  all.completeness_mean_m += a.completeness_mean_m;
  all.chamfer_m += a.chamfer_m;
  seen.completeness_mean_m += v.completeness_mean_m;
  seen.chamfer_m += v.chamfer_m;
  f5 += a.scores[0].fscore;
  f10 += a.scores[1].fscore;
  f5_seen += v.scores[0].fscore;
  f10_seen += v.scores[1].fscore;
}

void ScoreSum::Report(BenchReport& report, const std::string& case_name, const std::string& system,
                      const std::string& variant) const {
  if (n == 0) return;
  const auto k = static_cast<double>(n);
  report.Add(case_name, system, "fscore_5mm", f5 / k, "", variant);
  report.Add(case_name, system, "fscore_1cm", f10 / k, "", variant);
  report.Add(case_name, system, "chamfer_mm", 1000 * all.chamfer_m / k, "mm", variant);
  report.Add(case_name, system, "accuracy_mm", 1000 * all.accuracy_mean_m / k, "mm", variant);
  report.Add(case_name, system, "accuracy_median_mm", 1000 * all.accuracy_median_m / k, "mm",
             variant);
  report.Add(case_name, system, "completeness_mm", 1000 * all.completeness_mean_m / k, "mm",
             variant);
  report.Add(case_name, system, "fscore_5mm_visible", f5_seen / k, "", variant);
  report.Add(case_name, system, "fscore_1cm_visible", f10_seen / k, "", variant);
  report.Add(case_name, system, "chamfer_mm_visible", 1000 * seen.chamfer_m / k, "mm", variant);
  report.Add(case_name, system, "completeness_mm_visible", 1000 * seen.completeness_mean_m / k,
             "mm", variant);
}

}  // namespace telemesh::harness
