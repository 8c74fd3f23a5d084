#include "telemesh/registration/multi_view.hpp"

#include <cmath>
#include <numbers>

namespace telemesh::registration {
namespace {

// F_K of Algorithm 1: the clouds of every camera but `skip`, in the world frame at their current
// poses (positions and normals).
void BuildUnion(std::span<const PointCloud> clouds, std::span<const Transform3d> poses,
                std::size_t skip, PointCloud& out) {
  out.Clear();
  for (std::size_t j = 0; j < clouds.size(); ++j) {
    if (j == skip) continue;
    const Transform3f T = poses[j].cast<float>();
    const PointCloud& c = clouds[j];
    for (std::size_t k = 0; k < c.size(); ++k) {
      out.positions.push_back(T * c.positions[k]);
      out.normals.push_back(T.Rotate(c.normals[k]));
    }
  }
}

}  // namespace

MultiViewResult AlignMultiView(std::span<const PointCloud> clouds,
                               std::span<const Transform3d> T_world_cam,
                               const MultiViewConfig& config, const Parallel& pool) {
  MultiViewResult out;
  const std::size_t n = std::min(clouds.size(), T_world_cam.size());
  out.T_world_cam.assign(T_world_cam.begin(), T_world_cam.begin() + static_cast<std::ptrdiff_t>(n));
  out.cameras.resize(n);
  PointCloud others;
  NearestNeighbors index;
  IcpScratch scratch;
  auto usable = [&](std::size_t i) {
    return clouds[i].size() >= 6 && clouds[i].normals.size() == clouds[i].size();
  };
  auto residuals = [&](std::size_t i) {
    BuildUnion(clouds.first(n), out.T_world_cam, i, others);
    index.Build(others.positions);
    return EvaluateAlignment(clouds[i], others, index, out.T_world_cam[i],
                             config.residual_distance_m, pool);
  };
  for (std::size_t i = 0; i < n; ++i) out.cameras[i].before = residuals(i);

  // Seed 000 Algorithm 1, as corrected: v = |e - e_hat| / e_hat, the inner loop over every camera.
  double e_hat = 0;
  bool first_pass = true;
  for (int round = 0; round < config.max_rounds && n >= 2; ++round) {
    double e = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (static_cast<int>(i) == config.reference || !usable(i)) continue;
      BuildUnion(clouds.first(n), out.T_world_cam, i, others);  // F_K, K = {1..n} \ i
      index.Build(others.positions);
      const IcpResult r = AlignPointToPlane(clouds[i], others, index, out.T_world_cam[i],
                                            config.icp, pool, &scratch, &T_world_cam[i]);
      out.T_world_cam[i] = r.T_target_source;
      e += r.mean_abs_m;  // "returns the average error per point"
    }
    out.round_error.push_back(e);
    out.rounds = round + 1;
    double v = 1;
    if (first_pass) {
      first_pass = false;
    } else {
      v = e_hat > 0 ? std::abs(e - e_hat) / e_hat : 0.0;
    }
    e_hat = e;
    if (v < config.tau) {
      out.converged = true;
      break;
    }
  }

  for (std::size_t i = 0; i < n; ++i) {
    CameraResiduals& c = out.cameras[i];
    c.after = residuals(i);
    c.correction = T_world_cam[i].Inverse() * out.T_world_cam[i];
    c.correction_rot_deg =
        RotationAngleRad(Transform3d::Identity(), c.correction) * 180.0 / std::numbers::pi;
    c.correction_trans_m = c.correction.t.norm();
  }
  return out;
}

}  // namespace telemesh::registration
