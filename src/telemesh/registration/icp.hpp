// Point-to-plane ICP (Chen & Medioni 1991) solved by Gauss–Newton on the 6-DoF twist, with a
// robust kernel whose scale comes from the median absolute deviation of the residuals, nearest
// neighbours from a kd-tree (nanoflann) and a correspondence distance that shrinks coarse to fine.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/registration/gauss_newton.hpp"

namespace telemesh::registration {

// Exact nearest neighbours in 3D (a kd-tree over a copy of the points). Thread-safety: Nearest is
// safe to call concurrently after Build.
class NearestNeighbors {
 public:
  NearestNeighbors();
  ~NearestNeighbors();
  NearestNeighbors(NearestNeighbors&&) noexcept;
  NearestNeighbors& operator=(NearestNeighbors&&) noexcept;

  void Build(std::span<const Eigen::Vector3f> points);
  std::size_t size() const;
  // The nearest point to q closer than sqrt(max_dist2): its index and squared distance. False if
  // none.
  bool Nearest(const Eigen::Vector3f& q, float max_dist2, std::uint32_t& index, float& dist2) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One representative per voxel of side voxel_m: the mean position and the normalized mean normal
// (first colour and label). `out` is overwritten. voxel_m <= 0 copies the cloud.
void VoxelDownsample(const PointCloud& in, double voxel_m, PointCloud& out);

struct IcpConfig {
  int max_iterations = 40;
  // Correspondence distance: starts at max_distance_m and shrinks by distance_shrink per iteration
  // down to min_distance_m (coarse to fine). Equal values keep it fixed.
  double max_distance_m = 0.10;
  double min_distance_m = 0.015;
  double distance_shrink = 0.85;
  RobustKernel kernel = RobustKernel::kTukey;
  // Kernel threshold in units of the robust scale sigma = 1.4826 * MAD(residuals): 4.685 (Tukey)
  // and 1.345 (Huber) give 95 % efficiency on Gaussian residuals.
  double kernel_sigmas = 4.685;
  double min_sigma_m = 1e-5;
  double kernel_min_fraction = 0.0;  // threshold >= this * current correspondence distance // floor
                                     // of sigma (noise-free data has MAD 0)
  // Directions of the update whose Gauss–Newton eigenvalue is below this fraction of the largest
  // are left out (degenerate geometry, e.g. only a floor in common).
  double degenerate_ratio = 1e-3;
  // Stiffness of a prior towards the believed pose (prior_center, else `initial`), as a fraction of
  // the largest Gauss–Newton eigenvalue; 0 = none.
  double prior_ratio = 0.0;
  double max_normal_angle_deg = 60;  // reject pairs whose normals disagree more (if both have them)
  double stop_rotation_rad = 1e-7;   // converged when an update is smaller than both ...
  double stop_translation_m = 1e-7;  // ... once the distance has reached min_distance_m
};

struct IcpResult {
  Transform3d T_target_source;  // the refined pose of the source in the target's frame
  int iterations = 0;
  bool converged = false;
  // At the final pose and min_distance_m: over the source points with a correspondence.
  double rms_m = 0;            // point-to-plane RMS
  double mean_abs_m = 0;       // mean |point-to-plane residual| (seed 000's "average error")
  double inlier_fraction = 0;  // source points with a correspondence / source points
  std::size_t correspondences = 0;
};

// Residuals of `source` (its own frame) placed at T_target_source against `target` (positions
// and normals, indexed by `index`), counting pairs closer than max_distance_m.
struct AlignmentResiduals {
  double rms_m = 0, mean_abs_m = 0, inlier_fraction = 0;
  std::size_t correspondences = 0;
};
AlignmentResiduals EvaluateAlignment(const PointCloud& source, const PointCloud& target,
                                     const NearestNeighbors& index,
                                     const Transform3d& T_target_source, double max_distance_m,
                                     const Parallel& pool);

// Reused buffers of one ICP (per-point residuals and pairs).
struct IcpScratch {
  std::vector<float> residual;  // NaN = no correspondence
  std::vector<std::uint32_t> match;
  std::vector<float> sorted;
};

// Aligns `source` to `target` from `initial` (T_target_source). Preconditions: target has normals
// (unit), `index` was built on target.positions. Point-to-plane residual r = n_q . (T p - q);
// the Gauss–Newton step linearizes T <- exp(xi) T with J = [(T p) x n_q, n_q].
IcpResult AlignPointToPlane(const PointCloud& source, const PointCloud& target,
                            const NearestNeighbors& index, const Transform3d& initial,
                            const IcpConfig& config, const Parallel& pool,
                            IcpScratch* scratch = nullptr,
                            const Transform3d* prior_center = nullptr);

}  // namespace telemesh::registration
