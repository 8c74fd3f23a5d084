// Scores of reconstructed meshes against the ground truth, summed over a case's evaluated frames
// and written as the contract's accuracy metrics (docs/benchmarks.md).
#pragma once

#include <cstddef>
#include <string>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/harness/report.hpp"

namespace telemesh::harness {

// Add one frame's mesh per evaluated frame; Report writes the means over them: fscore_5mm,
// fscore_1cm, chamfer_mm, accuracy_mm, accuracy_median_mm, completeness_mm against the whole
// truth, and fscore_5mm_visible, fscore_1cm_visible, chamfer_mm_visible, completeness_mm_visible
// against its visible part. Distances are from 100,000 samples of each mesh to the exact closest
// point on the other (eval::CompareMeshes, seed 1). An empty mesh counts as a frame scoring 0.
struct ScoreSum {
  eval::SurfaceMetrics all, seen;  // sums of the distance fields
  double f5 = 0, f10 = 0, f5_seen = 0, f10_seen = 0;
  std::size_t n = 0;  // frames added

  void Add(const TriangleMesh& mesh, const TriangleMesh& truth, const TriangleMesh& visible,
           const Parallel& pool);
  // Nothing when no frame was added.
  void Report(BenchReport& report, const std::string& case_name, const std::string& system,
              const std::string& variant) const;
};

}  // namespace telemesh::harness
