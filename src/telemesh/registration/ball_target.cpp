#include "telemesh/registration/ball_target.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "telemesh/core/alignment.hpp"
#include "telemesh/core/camera.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::registration {
namespace {

using Eigen::Vector3d;

double Tukey(double r, double c) {
  if (std::abs(r) >= c) return 0.0;
  const double u = r / c;
  return (1.0 - u * u) * (1.0 - u * u);
}

// Unconstrained sphere through the points (algebraic fit: |p|^2 = 2 p.c + k, k = R^2 - |c|^2):
// returns the radius, or 0 if the system is singular.
double FreeRadius(const std::vector<Vector3d>& p, const std::vector<double>& w) {
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
  Eigen::Vector4d b = Eigen::Vector4d::Zero();
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (w[i] <= 0) continue;
    const Eigen::Vector4d row(2 * p[i].x(), 2 * p[i].y(), 2 * p[i].z(), 1.0);
    A += w[i] * row * row.transpose();
    b += w[i] * row * p[i].squaredNorm();
  }
  const Eigen::LDLT<Eigen::Matrix4d> ldlt(A);
  if (ldlt.info() != Eigen::Success) return 0.0;
  const Eigen::Vector4d x = ldlt.solve(b);
  const double r2 = x[3] + x.head<3>().squaredNorm();
  return r2 > 0 && std::isfinite(r2) ? std::sqrt(r2) : 0.0;
}

// Fixed-radius sphere fit by Gauss-Newton with Tukey weights, from the cap's centroid pushed half
// a radius along its ray (the centre of a visible cap lies behind it). Returns false if it does not
// settle.
bool FitSphere(const std::vector<Vector3d>& p, double radius, double cut, Vector3d& c,
               std::vector<double>& w) {
  Vector3d mean = Vector3d::Zero();
  for (const Vector3d& q : p) mean += q;
  mean /= static_cast<double>(p.size());
  c = mean + 0.5 * radius * mean.normalized();
  w.assign(p.size(), 1.0);
  for (int it = 0; it < 30; ++it) {
    // The first iterations use a wide cut-off so that a poor start still sees every point.
    const double cut_it = it < 5 ? 4 * cut : cut;
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    Vector3d g = Vector3d::Zero();
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Vector3d d = c - p[i];
      const double n = d.norm();
      if (n < 1e-9) {
        w[i] = 0;
        continue;
      }
      const double r = n - radius;
      w[i] = Tukey(r, cut_it);
      const Vector3d J = d / n;
      H += w[i] * J * J.transpose();
      g += w[i] * J * r;
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(H);
    if (ldlt.info() != Eigen::Success) return false;
    const Vector3d step = ldlt.solve(-g);
    if (!step.allFinite()) return false;
    c += step;
    if (step.norm() < 1e-7 && it >= 6) break;
  }
  return c.allFinite();
}

}  // namespace

void MedianBackground(std::span<const Image<std::uint16_t>* const> frames,
                      Image<std::uint16_t>& out) {
  if (frames.empty()) {
    out = Image<std::uint16_t>();
    return;
  }
  out.Resize(frames[0]->width(), frames[0]->height());
  const std::size_t m = frames.size();
  std::vector<std::uint32_t> values(m);
  for (std::size_t i = 0; i < out.size(); ++i) {
    for (std::size_t j = 0; j < m; ++j) {
      const std::uint16_t v = frames[j]->data()[i];
      values[j] = v == 0 ? 0x10000u : v;  // no depth sorts as farthest
    }
    std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(m / 2),
                     values.end());
    const std::uint32_t median = values[m / 2];
    out.data()[i] = median >= 0x10000u ? 0 : static_cast<std::uint16_t>(median);
  }
}

std::optional<BallDetection> DetectBall(const DepthImage& depth,
                                        const Image<std::uint16_t>& background,
                                        const std::vector<Eigen::Vector2f>& rays,
                                        const PinholeIntrinsics& intrinsics,
                                        const BallTargetConfig& config, BallScratch& s) {
  const int W = depth.width(), H = depth.height();
  const std::size_t n = static_cast<std::size_t>(W) * static_cast<std::size_t>(H);
  if (background.width() != W || background.height() != H || rays.size() != n) return std::nullopt;
  const std::uint16_t* d = depth.raw.data();
  const std::uint16_t* bg = background.data();
  const double to_m = 1.0 / depth.units_per_m;
  const auto margin = static_cast<int>(config.foreground_m * depth.units_per_m);
  s.foreground.assign(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    s.foreground[i] = d[i] != 0 && (bg[i] == 0 || static_cast<int>(d[i]) < bg[i] - margin);
  }
  // Depth-connected blobs (4-neighbours, steps below 3 cm).
  s.label.assign(n, -1);
  const auto jump = static_cast<int>(0.03 * depth.units_per_m);
  const double f = 0.5 * (intrinsics.fx + intrinsics.fy);
  const double R = config.radius_m;
  std::optional<BallDetection> best;
  std::int32_t next = 0;
  for (std::size_t seed = 0; seed < n; ++seed) {
    if (!s.foreground[seed] || s.label[seed] >= 0) continue;
    s.pixels.clear();
    s.stack.assign(1, static_cast<std::uint32_t>(seed));
    s.label[seed] = next;
    while (!s.stack.empty()) {
      const std::uint32_t i = s.stack.back();
      s.stack.pop_back();
      s.pixels.push_back(i);
      const int x = static_cast<int>(i % static_cast<std::uint32_t>(W));
      const int y = static_cast<int>(i / static_cast<std::uint32_t>(W));
      const auto visit = [&](int xx, int yy) {
        if (xx < 0 || yy < 0 || xx >= W || yy >= H) return;
        const std::size_t j = static_cast<std::size_t>(yy) * static_cast<std::size_t>(W) +
                              static_cast<std::size_t>(xx);
        if (!s.foreground[j] || s.label[j] >= 0 || std::abs(int{d[j]} - int{d[i]}) > jump) return;
        s.label[j] = next;
        s.stack.push_back(static_cast<std::uint32_t>(j));
      };
      visit(x - 1, y);
      visit(x + 1, y);
      visit(x, y - 1);
      visit(x, y + 1);
    }
    ++next;
    if (s.pixels.size() < 30) continue;
    // Plausible size: the blob against the disc the ball would cover at its median depth.
    std::nth_element(s.pixels.begin(),
                     s.pixels.begin() + static_cast<std::ptrdiff_t>(s.pixels.size() / 2),
                     s.pixels.end(), [&](std::uint32_t a, std::uint32_t b) { return d[a] < d[b]; });
    const double z_mid = d[s.pixels[s.pixels.size() / 2]] * to_m + 0.5 * R;  // ~ centre depth
    const double disc_px = std::numbers::pi * (f * R / z_mid) * (f * R / z_mid);
    const double coverage = static_cast<double>(s.pixels.size()) / disc_px;
    if (coverage < config.min_coverage || coverage > config.max_coverage) continue;
    s.points.clear();
    for (const std::uint32_t i : s.pixels) {
      const double z = d[i] * to_m;
      s.points.emplace_back(rays[i].x() * z, rays[i].y() * z, z);
    }
    Vector3d c;
    if (!FitSphere(s.points, R, config.inlier_m, c, s.weights)) continue;
    double sum = 0, wsum = 0;
    int inliers = 0;
    for (std::size_t i = 0; i < s.points.size(); ++i) {
      if (s.weights[i] <= 0) continue;
      const double r = (s.points[i] - c).norm() - R;
      sum += r * r;
      wsum += 1;
      ++inliers;
    }
    if (inliers < 20 || inliers < 0.6 * static_cast<double>(s.points.size())) continue;
    const double rms = std::sqrt(sum / wsum);
    if (rms > config.max_rms_m) continue;
    const double free_r = FreeRadius(s.points, s.weights);
    if (std::abs(free_r - R) > config.radius_tolerance * R) continue;
    if (!best || rms < best->rms_m) {
      best = BallDetection{.centre = c,
                           .rms_m = rms,
                           .free_radius_m = free_r,
                           .points = inliers,
                           .coverage = coverage};
    }
  }
  return best;
}

BallCalibrator::BallCalibrator(const Rig& rig, const BallTargetConfig& config)
    : rig_(rig), config_(config) {
  rays_.resize(rig.size());
  depth_.resize(rig.size());
  present_.resize(rig.size());
  for (std::size_t i = 0; i < rig.size(); ++i)
    rays_[i] = BuildRayTable(rig.sensors[i].depth_camera);
}

void BallCalibrator::Add(const FrameSet& set) {
  std::int64_t t_min = 0, t_max = 0;
  bool first = true;
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= rig_.size() || f.depth.raw.empty()) continue;
    t_min = first ? f.t_capture_ns : std::min(t_min, f.t_capture_ns);
    t_max = first ? f.t_capture_ns : std::max(t_max, f.t_capture_ns);
    first = false;
  }
  if (first) return;
  if (static_cast<double>(t_max - t_min) * 1e-6 > config_.max_skew_ms) {
    ++skipped_skew_;
    return;
  }
  for (std::size_t c = 0; c < rig_.size(); ++c) {
    depth_[c].emplace_back();
    present_[c].push_back(0);
  }
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= rig_.size() || f.depth.raw.empty()) continue;
    const CameraModel& cam = rig_.sensors[f.sensor_id].depth_camera;
    if (f.depth.width() != cam.intrinsics.width || f.depth.height() != cam.intrinsics.height)
      continue;
    depth_[f.sensor_id].back() = f.depth;
    present_[f.sensor_id].back() = 1;
  }
  sets_.push_back(static_cast<int>(set.index));
}

Expected<BallCalibrator::Solution> BallCalibrator::Solve(const Parallel& pool) const {
  const std::size_t cams = rig_.size(), sets = sets_.size();
  const auto ref = static_cast<std::size_t>(config_.reference);
  if (ref >= cams) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("reference camera {}: the rig has {}", config_.reference, cams));
  }
  Solution out;
  out.rig = rig_;
  out.cameras.resize(cams);
  out.frame_sets = static_cast<int>(sets) + skipped_skew_;
  out.skipped_skew = skipped_skew_;

  // 1. Background per camera: the per-pixel median of evenly spread frame sets, with "nothing
  // there" (0) counted as farthest. The ball moves, so most frames see the background at a pixel.
  // 2. The ball in every frame of every camera.
  std::vector<std::vector<std::optional<BallDetection>>> det(
      cams, std::vector<std::optional<BallDetection>>(sets));
  pool.For(0, static_cast<std::int64_t>(cams), 1, [&](std::int64_t cb, std::int64_t ce) {
    for (auto c = static_cast<std::size_t>(cb); c < static_cast<std::size_t>(ce); ++c) {
      std::vector<std::size_t> have;
      for (std::size_t k = 0; k < sets; ++k)
        if (present_[c][k]) have.push_back(k);
      if (have.empty()) continue;
      const std::size_t m = std::min<std::size_t>(
          have.size(), static_cast<std::size_t>(std::max(1, config_.background_frames)));
      std::vector<const Image<std::uint16_t>*> pick(m);
      for (std::size_t j = 0; j < m; ++j) pick[j] = &depth_[c][have[j * have.size() / m]].raw;
      Image<std::uint16_t> background;
      MedianBackground(pick, background);
      BallScratch scratch;
      for (const std::size_t k : have) {
        det[c][k] = DetectBall(depth_[c][k], background, rays_[c],
                               rig_.sensors[c].depth_camera.intrinsics, config_, scratch);
      }
    }
  });
  for (std::size_t c = 0; c < cams; ++c) {
    CameraReport& r = out.cameras[c];
    for (std::size_t k = 0; k < sets; ++k) {
      if (!det[c][k]) continue;
      ++r.detections;
      r.mean_fit_rms_m += det[c][k]->rms_m;
      r.mean_free_radius_m += det[c][k]->free_radius_m;
    }
    if (r.detections > 0) {
      r.mean_fit_rms_m /= r.detections;
      r.mean_free_radius_m /= r.detections;
    }
  }

  // 3. Initial poses relative to the reference (T_ref_c: camera c -> reference camera), camera by
  // camera in the order of most centres shared with the cameras already placed: RANSAC over
  // triples of centres, then Umeyama on the inliers.
  std::vector<Transform3d> T(cams, Transform3d::Identity());
  std::vector<std::uint8_t> placed(cams, 0);
  placed[ref] = 1;
  // ok[c][k]: detection kept.
  std::vector<std::vector<std::uint8_t>> ok(cams, std::vector<std::uint8_t>(sets, 0));
  for (std::size_t c = 0; c < cams; ++c)
    for (std::size_t k = 0; k < sets; ++k) ok[c][k] = det[c][k].has_value();
  // The ball's position in the reference frame per set, from the placed cameras that saw it.
  const auto position = [&](std::size_t k, Vector3d& x) {
    Vector3d sum = Vector3d::Zero();
    int count = 0;
    for (std::size_t c = 0; c < cams; ++c) {
      if (!placed[c] || !ok[c][k]) continue;
      sum += T[c] * det[c][k]->centre;
      ++count;
    }
    if (count > 0) x = sum / count;
    return count;
  };
  for (std::size_t round = 1; round < cams; ++round) {
    std::size_t pick = cams;
    int pick_shared = -1;
    for (std::size_t c = 0; c < cams; ++c) {
      if (placed[c]) continue;
      int shared = 0;
      Vector3d x;
      for (std::size_t k = 0; k < sets; ++k) shared += ok[c][k] && position(k, x) > 0;
      if (shared > pick_shared) {
        pick = c;
        pick_shared = shared;
      }
    }
    if (pick_shared < 4) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("camera {} ({}): the ball was found in {} frame set(s) it shares with "
                      "the cameras already solved ({} detections of its own); 4 or more "
                      "are needed: carry the ball where both see it",
                      pick, rig_.sensors[pick].name, std::max(pick_shared, 0),
                      out.cameras[pick].detections));
    }
    std::vector<Vector3d> src, dst;
    std::vector<std::size_t> at;
    for (std::size_t k = 0; k < sets; ++k) {
      Vector3d x;
      if (ok[pick][k] && position(k, x) > 0) {
        src.push_back(det[pick][k]->centre);
        dst.push_back(x);
        at.push_back(k);
      }
    }
    // Deterministic RANSAC: triples from a fixed linear congruential sequence.
    std::uint64_t state = 0x9E3779B97F4A7C15ull;
    const auto next_index = [&](std::size_t bound) {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      return static_cast<std::size_t>((state >> 33) % bound);
    };
    std::vector<std::uint8_t> best_in;
    std::size_t best_count = 0;
    for (int trial = 0; trial < 300; ++trial) {
      const std::size_t a = next_index(src.size()), b = next_index(src.size()),
                        e = next_index(src.size());
      if (a == b || b == e || a == e) continue;
      const Vector3d s3[3] = {src[a], src[b], src[e]}, d3[3] = {dst[a], dst[b], dst[e]};
      if ((s3[1] - s3[0]).cross(s3[2] - s3[0]).norm() < 1e-4) continue;  // nearly collinear
      const SimilarityTransform fit = Umeyama(s3, d3, false);
      std::vector<std::uint8_t> in(src.size(), 0);
      std::size_t count = 0;
      for (std::size_t i = 0; i < src.size(); ++i) {
        in[i] = (fit.R * src[i] + fit.t - dst[i]).norm() < config_.pair_inlier_m;
        count += in[i];
      }
      if (count > best_count) {
        best_count = count;
        best_in = std::move(in);
      }
    }
    if (best_count < 4) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("camera {} ({}): its {} ball centres agree with the other cameras' "
                      "in fewer than 4 frame sets (within {} m)",
                      pick, rig_.sensors[pick].name, src.size(), config_.pair_inlier_m));
    }
    std::vector<Vector3d> s_in, d_in;
    for (std::size_t i = 0; i < src.size(); ++i) {
      if (best_in[i]) {
        s_in.push_back(src[i]);
        d_in.push_back(dst[i]);
      } else {
        ok[pick][at[i]] = 0;
      }
    }
    const SimilarityTransform fit = Umeyama(s_in, d_in, false);
    T[pick] = Transform3d::FromRt(fit.R, fit.t);
    placed[pick] = 1;
  }

  // 4. Joint refinement: alternate the ball positions (mean of the cameras' centres) and each
  // camera's pose (Umeyama onto those positions), dropping centres far from the consensus.
  std::vector<Vector3d> X(sets, Vector3d::Zero());
  std::vector<int> seen(sets, 0);
  const auto update_positions = [&] {
    for (std::size_t k = 0; k < sets; ++k) seen[k] = position(k, X[k]);
  };
  for (int pass = 0; pass < 3; ++pass) {
    for (int it = 0; it < 20; ++it) {
      update_positions();
      double moved = 0;
      for (std::size_t c = 0; c < cams; ++c) {
        if (c == ref) continue;
        std::vector<Vector3d> src, dst;
        for (std::size_t k = 0; k < sets; ++k) {
          if (ok[c][k] && seen[k] >= 2) {
            src.push_back(det[c][k]->centre);
            dst.push_back(X[k]);
          }
        }
        if (src.size() < 3) continue;
        const SimilarityTransform fit = Umeyama(src, dst, false);
        const Transform3d next = Transform3d::FromRt(fit.R, fit.t);
        moved = std::max(moved, TranslationDistance(next, T[c]) + RotationAngleRad(next, T[c]));
        T[c] = next;
      }
      if (moved < 1e-10) break;
    }
    // Outliers: centres further from the consensus than 4 robust sigmas (at least 3 mm).
    std::vector<double> res;
    for (std::size_t c = 0; c < cams; ++c)
      for (std::size_t k = 0; k < sets; ++k)
        if (ok[c][k] && seen[k] >= 2) res.push_back((T[c] * det[c][k]->centre - X[k]).norm());
    if (res.empty()) break;
    std::nth_element(res.begin(), res.begin() + static_cast<std::ptrdiff_t>(res.size() / 2),
                     res.end());
    const double cut = std::max(0.003, 4 * 1.4826 * res[res.size() / 2]);
    bool dropped = false;
    for (std::size_t c = 0; c < cams; ++c) {
      for (std::size_t k = 0; k < sets; ++k) {
        if (ok[c][k] && seen[k] >= 2 && (T[c] * det[c][k]->centre - X[k]).norm() > cut) {
          ok[c][k] = 0;
          dropped = true;
        }
      }
    }
    if (!dropped) break;
  }
  update_positions();

  // 5. Geometry of the ball's path: positions on a line leave the rotation about it free.
  std::vector<Vector3d> kept;
  for (std::size_t k = 0; k < sets; ++k)
    if (seen[k] >= 2) kept.push_back(X[k]);
  out.ball_positions = static_cast<int>(kept.size());
  if (kept.size() >= 3) {
    Vector3d mean = Vector3d::Zero();
    for (const Vector3d& x : kept) mean += x;
    mean /= static_cast<double>(kept.size());
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (const Vector3d& x : kept) C += (x - mean) * (x - mean).transpose();
    C /= static_cast<double>(kept.size());
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(C);
    out.spread_m = eig.eigenvalues().reverse().cwiseMax(0.0).cwiseSqrt();
  }
  if (out.spread_m[1] < 0.05) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("the ball's {} kept positions lie near a line (spread {:.3f} m, {:.3f} "
                    "m, {:.3f} m along their axes); move it through the whole volume, up, "
                    "down and sideways",
                    kept.size(), out.spread_m[0], out.spread_m[1], out.spread_m[2]));
  }
  if (out.spread_m[2] < 0.05) {
    out.warnings.push_back(fmt::format(
        "the ball's positions lie near a plane (spread {:.3f} m across it): the solution holds, "
        "but a path that also leaves the plane constrains it better",
        out.spread_m[2]));
  }

  // 6. The solved rig: the reference camera's believed pose is the gauge.
  const Transform3d& T_rig_ref = rig_.sensors[ref].T_rig_depth;
  for (std::size_t c = 0; c < cams; ++c) {
    CameraReport& r = out.cameras[c];
    const Transform3d believed = T_rig_ref.Inverse() * rig_.sensors[c].T_rig_depth;
    double before = 0, after = 0;
    for (std::size_t k = 0; k < sets; ++k) {
      if (!ok[c][k] || seen[k] < 2) continue;
      ++r.used;
      // Before: the consensus of the believed rig, the same kept centres.
      Vector3d sum = Vector3d::Zero();
      int count = 0;
      for (std::size_t o = 0; o < cams; ++o) {
        if (!ok[o][k]) continue;
        sum += (T_rig_ref.Inverse() * rig_.sensors[o].T_rig_depth) * det[o][k]->centre;
        ++count;
      }
      before += (believed * det[c][k]->centre - sum / count).squaredNorm();
      after += (T[c] * det[c][k]->centre - X[k]).squaredNorm();
    }
    if (r.used > 0) {
      r.rms_before_m = std::sqrt(before / r.used);
      r.rms_after_m = std::sqrt(after / r.used);
    }
    if (c == ref) continue;
    out.rig.sensors[c].T_rig_depth = T_rig_ref * T[c];
    r.correction_rot_deg =
        RotationAngleRad(out.rig.sensors[c].T_rig_depth, rig_.sensors[c].T_rig_depth) * 180.0 /
        std::numbers::pi;
    r.correction_trans_m =
        TranslationDistance(out.rig.sensors[c].T_rig_depth, rig_.sensors[c].T_rig_depth);
    if (r.used < 10) {
      out.warnings.push_back(
          fmt::format("camera {} ({}): only {} ball positions kept; 30 or more give a "
                      "sub-millimetre solution",
                      c, rig_.sensors[c].name, r.used));
    }
  }
  return out;
}

}  // namespace telemesh::registration
