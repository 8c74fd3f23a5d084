#include "telemesh/registration/icp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <nanoflann.hpp>

namespace telemesh::registration {
namespace {

// nanoflann's dataset interface over our own copy of the points.
struct CloudAdaptor {
  std::vector<Eigen::Vector3f> points;
  std::size_t kdtree_get_point_count() const { return points.size(); }
  float kdtree_get_pt(std::size_t i, std::size_t d) const {
    return points[i][static_cast<Eigen::Index>(d)];
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>,
                                                 CloudAdaptor, 3, std::uint32_t>;

constexpr std::int64_t kGrain = 2048;
constexpr float kNoMatch = std::numeric_limits<float>::quiet_NaN();

// Normal equations of the point-to-plane problem, accumulated per chunk.
struct Normal6 {
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
  double weight = 0;
  Normal6& operator+=(const Normal6& o) {
    H += o.H;
    g += o.g;
    weight += o.weight;
    return *this;
  }
};

// Finds the pair of every source point at pose T (NaN residual where none is closer than
// max_distance_m or the normals disagree).
void Match(const PointCloud& source, const PointCloud& target, const NearestNeighbors& index,
           const Transform3f& T, float max_distance_m, float min_normal_cos, const Parallel& pool,
           IcpScratch& s) {
  const std::size_t n = source.size();
  s.residual.resize(n);
  s.match.resize(n);
  const float max_d2 = max_distance_m * max_distance_m;
  const bool check_normals = !source.normals.empty() && min_normal_cos > -1.0f;
  pool.For(0, static_cast<std::int64_t>(n), kGrain, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t kk = a; kk < b; ++kk) {
      const auto k = static_cast<std::size_t>(kk);
      const Eigen::Vector3f p = T * source.positions[k];
      std::uint32_t j = 0;
      float d2 = 0;
      s.residual[k] = kNoMatch;
      if (!index.Nearest(p, max_d2, j, d2)) continue;
      const Eigen::Vector3f& nq = target.normals[j];
      if (check_normals && T.Rotate(source.normals[k]).dot(nq) < min_normal_cos) continue;
      s.match[k] = j;
      s.residual[k] = nq.dot(p - target.positions[j]);
    }
  });
}

// Robust scale: 1.4826 * median |r| (the residuals of a converging ICP are centred on 0).
double RobustSigma(const IcpScratch& s_in, IcpScratch& s, double floor_m) {
  s.sorted.clear();
  for (float r : s_in.residual)
    if (!std::isnan(r)) s.sorted.push_back(std::abs(r));
  if (s.sorted.empty()) return floor_m;
  auto mid = s.sorted.begin() + static_cast<std::ptrdiff_t>(s.sorted.size() / 2);
  std::nth_element(s.sorted.begin(), mid, s.sorted.end());
  return std::max(floor_m, 1.4826 * static_cast<double>(*mid));
}

AlignmentResiduals Summarize(const IcpScratch& s, std::size_t n) {
  AlignmentResiduals out;
  double sum2 = 0, sum1 = 0;
  for (float r : s.residual) {
    if (std::isnan(r)) continue;
    sum2 += static_cast<double>(r) * r;
    sum1 += std::abs(static_cast<double>(r));
    ++out.correspondences;
  }
  if (out.correspondences > 0) {
    const auto c = static_cast<double>(out.correspondences);
    out.rms_m = std::sqrt(sum2 / c);
    out.mean_abs_m = sum1 / c;
  }
  out.inlier_fraction =
      n > 0 ? static_cast<double>(out.correspondences) / static_cast<double>(n) : 0;
  return out;
}

float NormalCos(double deg) {
  return deg >= 180 ? -2.0f : static_cast<float>(std::cos(deg * std::numbers::pi / 180.0));
}

}  // namespace

struct NearestNeighbors::Impl {
  CloudAdaptor cloud;
  std::unique_ptr<Tree> tree;
};

NearestNeighbors::NearestNeighbors() : impl_(std::make_unique<Impl>()) {}
NearestNeighbors::~NearestNeighbors() = default;
NearestNeighbors::NearestNeighbors(NearestNeighbors&&) noexcept = default;
NearestNeighbors& NearestNeighbors::operator=(NearestNeighbors&&) noexcept = default;

void NearestNeighbors::Build(std::span<const Eigen::Vector3f> points) {
  impl_->tree.reset();
  impl_->cloud.points.assign(points.begin(), points.end());
  if (points.empty()) return;
  impl_->tree =
      std::make_unique<Tree>(3, impl_->cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
}

std::size_t NearestNeighbors::size() const { return impl_->cloud.points.size(); }

bool NearestNeighbors::Nearest(const Eigen::Vector3f& q, float max_dist2, std::uint32_t& index,
                               float& dist2) const {
  if (!impl_->tree) return false;
  std::uint32_t i = 0;
  float d2 = 0;
  if (impl_->tree->knnSearch(q.data(), 1, &i, &d2) != 1 || !(d2 < max_dist2)) return false;
  index = i;
  dist2 = d2;
  return true;
}

void VoxelDownsample(const PointCloud& in, double voxel_m, PointCloud& out) {
  if (voxel_m <= 0) {
    out = in;
    return;
  }
  const bool has_n = !in.normals.empty(), has_c = !in.colors.empty(), has_l = !in.labels.empty();
  const double inv = 1.0 / voxel_m;
  // Keys pack 21 bits per axis (+-10 km at 1 cm); sorting (key, index) groups each voxel's points.
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keys(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    const Eigen::Vector3f& p = in.positions[i];
    auto q = [&](float v) {
      const auto c = static_cast<std::int64_t>(std::floor(static_cast<double>(v) * inv));
      return static_cast<std::uint64_t>(std::clamp<std::int64_t>(c + (1 << 20), 0, (1 << 21) - 1));
    };
    keys[i] = {(q(p.x()) << 42) | (q(p.y()) << 21) | q(p.z()), static_cast<std::uint32_t>(i)};
  }
  std::sort(keys.begin(), keys.end());
  out.Clear();
  for (std::size_t a = 0; a < keys.size();) {
    std::size_t b = a;
    Eigen::Vector3d sum_p = Eigen::Vector3d::Zero(), sum_n = Eigen::Vector3d::Zero();
    while (b < keys.size() && keys[b].first == keys[a].first) {
      sum_p += in.positions[keys[b].second].cast<double>();
      if (has_n) sum_n += in.normals[keys[b].second].cast<double>();
      ++b;
    }
    const std::uint32_t first = keys[a].second;
    out.positions.push_back((sum_p / static_cast<double>(b - a)).cast<float>());
    if (has_n) {
      const double len = sum_n.norm();
      out.normals.push_back(len > 0 ? Eigen::Vector3f((sum_n / len).cast<float>())
                                    : in.normals[first]);
    }
    if (has_c) out.colors.push_back(in.colors[first]);
    if (has_l) out.labels.push_back(in.labels[first]);
    a = b;
  }
}

AlignmentResiduals EvaluateAlignment(const PointCloud& source, const PointCloud& target,
                                     const NearestNeighbors& index,
                                     const Transform3d& T_target_source, double max_distance_m,
                                     const Parallel& pool) {
  IcpScratch s;
  if (target.normals.size() != target.size() || index.size() != target.size()) return {};
  Match(source, target, index, T_target_source.cast<float>(), static_cast<float>(max_distance_m),
        -2.0f, pool, s);
  return Summarize(s, source.size());
}

IcpResult AlignPointToPlane(const PointCloud& source, const PointCloud& target,
                            const NearestNeighbors& index, const Transform3d& initial,
                            const IcpConfig& config, const Parallel& pool, IcpScratch* scratch,
                            const Transform3d* prior_center) {
  const Transform3d center = prior_center ? *prior_center : initial;
  IcpScratch local;
  IcpScratch& s = scratch ? *scratch : local;
  IcpResult result;
  result.T_target_source = initial;
  if (source.empty() || target.normals.size() != target.size() || index.size() != target.size())
    return result;
  const float min_cos = NormalCos(config.max_normal_angle_deg);
  const double d_min = std::min(config.min_distance_m, config.max_distance_m);
  double d = config.max_distance_m;
  Transform3d T = initial;
  for (int it = 0; it < config.max_iterations; ++it) {
    result.iterations = it + 1;
    const Transform3f Tf = T.cast<float>();
    Match(source, target, index, Tf, static_cast<float>(d), min_cos, pool, s);
    // The kernel never rejects what the current correspondence distance still admits by more than
    // kernel_min_fraction: early, coarse iterations keep the large residuals of misaligned views.
    const double c = std::max(config.kernel_sigmas * RobustSigma(s, s, config.min_sigma_m),
                              config.kernel_min_fraction * d);
    const Eigen::Matrix3f R = Tf.R;
    const Eigen::Vector3f t = Tf.t;
    const Normal6 ne = pool.Reduce(
        0, static_cast<std::int64_t>(source.size()), kGrain, Normal6{},
        [&](std::int64_t a, std::int64_t b, Normal6 acc) {
          for (std::int64_t kk = a; kk < b; ++kk) {
            const auto k = static_cast<std::size_t>(kk);
            const float r = s.residual[k];
            if (std::isnan(r)) continue;
            const double w = KernelWeight(config.kernel, static_cast<double>(r), c);
            if (w <= 0) continue;
            const Eigen::Vector3d p = (R * source.positions[k] + t).cast<double>();
            const Eigen::Vector3d nq = target.normals[s.match[k]].cast<double>();
            Eigen::Matrix<double, 6, 1> J;
            J << p.cross(nq), nq;
            acc.H.noalias() += w * J * J.transpose();
            acc.g.noalias() += (w * static_cast<double>(r)) * J;
            acc.weight += w;
          }
          return acc;
        },
        [](Normal6 a, const Normal6& b) { return a += b; });
    if (ne.weight < 6) break;
    // Gauss–Newton step on the twist xi = (omega, v): H xi = -g, solved in H's eigenbasis without
    // the directions the geometry does not constrain (a plane leaves three: sliding along it and
    // turning about its normal), so that noise cannot move the pose along them (Zhang, Kaess and
    // Singh 2016, degeneracy-aware solution remapping).
    Eigen::Matrix<double, 6, 6> H = ne.H;
    Eigen::Matrix<double, 6, 1> g = ne.g;
    if (config.prior_ratio > 0) {
      // A prior pulling the pose to prior_center (stiffness prior_ratio * the largest eigenvalue
      // of H): directions the data constrain well are decided by the data, weak ones stay at the
      // believed pose instead of wandering with the noise.
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> e0(ne.H,
                                                                          Eigen::EigenvaluesOnly);
      const double p = config.prior_ratio * e0.eigenvalues()(5);
      const Eigen::AngleAxisd aa(T.R * center.R.transpose());
      Eigen::Matrix<double, 6, 1> dev;
      dev << aa.angle() * aa.axis(), T.t - center.t;
      H += p * Eigen::Matrix<double, 6, 6>::Identity();
      g += p * dev;
    }
    const Vector6d xi = SolveDegenerateAware(H, g, config.degenerate_ratio);
    if (!xi.allFinite()) break;
    const double angle = xi.head<3>().norm();
    const Eigen::Vector3d v = xi.tail<3>();
    const Transform3d step = TwistStep(xi);
    T = step * T;
    const bool small = angle < config.stop_rotation_rad && v.norm() < config.stop_translation_m;
    if (small && d <= d_min) {
      result.converged = true;
      break;
    }
    d = std::max(d_min, d * config.distance_shrink);
  }
  result.T_target_source = T;
  Match(source, target, index, T.cast<float>(), static_cast<float>(d_min), min_cos, pool, s);
  const AlignmentResiduals r = Summarize(s, source.size());
  result.rms_m = r.rms_m;
  result.mean_abs_m = r.mean_abs_m;
  result.inlier_fraction = r.inlier_fraction;
  result.correspondences = r.correspondences;
  return result;
}

}  // namespace telemesh::registration
