#include "telemesh/eval/trajectory_metrics.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace telemesh::eval {
namespace {

struct Match {
  std::size_t est, ref;
  double dt;
};

// Greedy unique association by smallest time difference, as TUM's associate.py does.
std::vector<Match> Associate(std::span<const TimedPose> est, std::span<const TimedPose> ref,
                             double max_dt) {
  std::vector<std::size_t> order(ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return ref[a].t_s < ref[b].t_s; });
  std::vector<Match> candidates;
  for (std::size_t i = 0; i < est.size(); ++i) {
    const auto it = std::lower_bound(order.begin(), order.end(), est[i].t_s,
                                     [&](std::size_t r, double t) { return ref[r].t_s < t; });
    for (auto jt : {it, it == order.begin() ? order.end() : it - 1}) {
      if (jt == order.end()) continue;
      const double dt = std::abs(ref[*jt].t_s - est[i].t_s);
      if (dt <= max_dt) candidates.push_back({i, *jt, dt});
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Match& a, const Match& b) {
    return a.dt != b.dt ? a.dt < b.dt : a.est < b.est;
  });
  std::vector<char> est_used(est.size(), 0), ref_used(ref.size(), 0);
  std::vector<Match> matches;
  for (const Match& m : candidates) {
    if (est_used[m.est] || ref_used[m.ref]) continue;
    est_used[m.est] = ref_used[m.ref] = 1;
    matches.push_back(m);
  }
  std::sort(matches.begin(), matches.end(),
            [&](const Match& a, const Match& b) { return est[a.est].t_s < est[b.est].t_s; });
  return matches;
}

double Rms(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return v.empty() ? 0 : std::sqrt(s / static_cast<double>(v.size()));
}

}  // namespace

Expected<TrajectoryMetrics> CompareTrajectories(std::span<const TimedPose> estimate,
                                                std::span<const TimedPose> reference,
                                                const TrajectoryConfig& config) {
  const std::vector<Match> matches = Associate(estimate, reference, config.max_time_difference_s);
  if (matches.size() < 3) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("only {} of {} estimated poses match a reference pose within {} s "
                                 "({} reference poses); at least 3 are needed",
                                 matches.size(), estimate.size(), config.max_time_difference_s,
                                 reference.size()));
  }
  std::vector<Eigen::Vector3d> src, dst;
  for (const Match& m : matches) {
    src.push_back(estimate[m.est].T_world_cam.t);
    dst.push_back(reference[m.ref].T_world_cam.t);
  }
  SimilarityTransform align;
  if (config.alignment != Alignment::kNone) {
    align = Umeyama(src, dst, config.alignment == Alignment::kSimilarity);
  }
  TrajectoryMetrics out;
  out.matched = matches.size();
  out.T_ref_est = Transform3d::FromRt(align.R, align.t);
  out.scale = align.s;
  // Estimated poses in the reference frame: rotate, scale the translation, shift.
  std::vector<Transform3d> aligned(matches.size());
  std::vector<double> ate(matches.size());
  for (std::size_t k = 0; k < matches.size(); ++k) {
    const Transform3d& P = estimate[matches[k].est].T_world_cam;
    aligned[k] = Transform3d::FromRt(align.R * P.R, align.s * (align.R * P.t) + align.t);
    ate[k] = (aligned[k].t - reference[matches[k].ref].T_world_cam.t).norm();
  }
  out.ate_rmse_m = Rms(ate);
  double sum = 0;
  for (double e : ate) sum += e;
  out.ate_mean_m = sum / static_cast<double>(ate.size());
  out.ate_max_m = *std::max_element(ate.begin(), ate.end());
  std::vector<double> sorted = ate;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                   sorted.end());
  out.ate_median_m = sorted[sorted.size() / 2];
  // Relative pose error (Sturm et al. 2012, eq. 1): E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j).
  std::vector<double> rpe_t, rpe_r;
  const auto delta = static_cast<std::size_t>(std::max(1, config.rpe_delta_frames));
  for (std::size_t i = 0; i + delta < matches.size(); ++i) {
    const Transform3d& Qi = reference[matches[i].ref].T_world_cam;
    const Transform3d& Qj = reference[matches[i + delta].ref].T_world_cam;
    const Transform3d E =
        (Qi.Inverse() * Qj).Inverse() * (aligned[i].Inverse() * aligned[i + delta]);
    rpe_t.push_back(E.t.norm());
    rpe_r.push_back(RotationAngleRad(Transform3d::Identity(), E) * 180.0 / M_PI);
  }
  out.rpe_trans_rmse_m = Rms(rpe_t);
  out.rpe_rot_rmse_deg = Rms(rpe_r);
  return out;
}

}  // namespace telemesh::eval
