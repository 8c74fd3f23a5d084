// Accuracy of a reconstruction against a reference surface. Distances run from uniform samples of
// one surface to the exact closest point on the other's triangles (never between two sample sets:
// that has a floor of about 6 mm Chamfer on a room, see docs/benchmarks.md), so a mesh compared
// with itself scores 0.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/bvh.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::eval {

struct SurfaceMetricsConfig {
  std::size_t samples = 200000;                      // uniform samples drawn on each mesh
  std::uint64_t seed = 1;                            // sampling is deterministic for a seed
  std::vector<double> thresholds_m = {0.005, 0.01};  // precision / recall / F-score thresholds
};

struct ThresholdScores {
  double threshold_m = 0;
  double precision = 0;  // fraction of prediction samples within the threshold of the reference
  double recall = 0;     // fraction of reference samples within the threshold of the prediction
  double fscore = 0;     // harmonic mean of precision and recall (0 when both are 0)
};

struct SurfaceMetrics {
  double accuracy_mean_m = 0;  // mean distance prediction -> reference
  double accuracy_median_m = 0;
  double accuracy_p90_m = 0;
  double completeness_mean_m = 0;  // mean distance reference -> prediction
  double completeness_median_m = 0;
  double completeness_p90_m = 0;
  double chamfer_m = 0;                 // (accuracy_mean + completeness_mean) / 2
  std::vector<ThresholdScores> scores;  // one per configured threshold, same order
  std::size_t prediction_samples = 0, reference_samples = 0;
};

// `n` points drawn uniformly by area on the mesh's triangles (normals are the faces').
// Deterministic for a seed. Precondition: the mesh has at least one triangle of non-zero area, else
// the result is empty.
PointCloud SampleSurface(const TriangleMesh& mesh, std::size_t n, std::uint64_t seed);

// Distance from each point to the surface indexed by `bvh`, in parallel on `pool`.
std::vector<float> DistancesToSurface(std::span<const Eigen::Vector3f> points,
                                      const TriangleBvh& bvh, const Parallel& pool);

// Mesh against mesh. Precondition: both have triangles.
SurfaceMetrics CompareMeshes(const TriangleMesh& prediction, const TriangleMesh& reference,
                             const SurfaceMetricsConfig& config, const Parallel& pool);

// Statistics from precomputed distances both ways (for points against a mesh, or other pairings).
SurfaceMetrics MetricsFromDistances(std::span<const float> prediction_to_reference,
                                    std::span<const float> reference_to_prediction,
                                    std::span<const double> thresholds_m);

}  // namespace telemesh::eval
