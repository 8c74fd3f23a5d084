#include "telemesh/preprocess/segmentation.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include <fmt/format.h>
#include <Eigen/Eigenvalues>

namespace telemesh::preprocess {
namespace {

Eigen::Vector3f BackProject(const PinholeF& k, int x, int y, float z) {
  return k.Unproject(static_cast<float>(x), static_cast<float>(y), z);
}

void EnsureMask(const DepthImage& depth, MaskImage& mask, std::uint8_t fill) {
  if (mask.width() != depth.width() || mask.height() != depth.height()) {
    mask.Resize(depth.width(), depth.height());
    mask.Fill(fill);
  }
}

}  // namespace

std::int64_t ThresholdMask(const DepthImage& depth, float z_max_m, MaskImage& mask) {
  mask.Resize(depth.width(), depth.height());
  const auto z_max = static_cast<std::uint32_t>(z_max_m * depth.units_per_m);
  std::int64_t fg = 0;
  const std::uint16_t* d = depth.raw.data();
  std::uint8_t* m = mask.data();
  for (std::size_t i = 0; i < depth.raw.size(); ++i) {
    m[i] = d[i] != 0 && d[i] < z_max;
    fg += m[i];
  }
  return fg;
}

Status BackgroundModel::Learn(const DepthImage& depth) {
  if (frames_ == 0) {
    width_ = depth.width();
    height_ = depth.height();
    units_per_m_ = depth.units_per_m;
    const std::size_t n = depth.raw.size();
    mean_.assign(n, 0.0f);
    m2_.assign(n, 0.0f);
    count_.assign(n, 0);
  } else if (depth.width() != width_ || depth.height() != height_) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("background model: frame {} is {}x{} but the model is {}x{}",
                                 frames_, depth.width(), depth.height(), width_, height_));
  }
  const std::uint16_t* d = depth.raw.data();
  for (std::size_t i = 0; i < depth.raw.size(); ++i) {
    if (d[i] == 0 || count_[i] == 0xFFFF) continue;
    const float v = static_cast<float>(d[i]);
    const float c = static_cast<float>(++count_[i]);
    const float delta = v - mean_[i];
    mean_[i] += delta / c;
    m2_[i] += delta * (v - mean_[i]);
  }
  ++frames_;
  return {};
}

Expected<std::int64_t> BackgroundModel::Apply(const DepthImage& depth, MaskImage& mask) const {
  if (frames_ == 0) {
    return MakeError(ErrorCode::kInvalidArgument, "background model: no frames learned yet");
  }
  if (depth.width() != width_ || depth.height() != height_) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("background model: the frame is {}x{} but the model is {}x{}",
                                 depth.width(), depth.height(), width_, height_));
  }
  EnsureMask(depth, mask, 1);
  const float scale = depth.units_per_m / units_per_m_;  // model units -> frame units
  const float margin = config_.min_margin_m * depth.units_per_m;
  const auto min_count = static_cast<std::uint16_t>(
      std::ceil(config_.min_valid_fraction * static_cast<float>(frames_)));
  std::int64_t fg = 0;
  const std::uint16_t* d = depth.raw.data();
  std::uint8_t* m = mask.data();
  for (std::size_t i = 0; i < depth.raw.size(); ++i) {
    if (d[i] == 0) {
      m[i] = 0;
      continue;
    }
    if (!m[i]) continue;
    if (count_[i] >= std::max<std::uint16_t>(1, min_count)) {
      const float sigma = count_[i] > 1 ? std::sqrt(m2_[i] / static_cast<float>(count_[i] - 1)) : 0;
      const float limit = (mean_[i] - config_.k_sigma * sigma) * scale - margin;
      m[i] = static_cast<float>(d[i]) < limit;
    }
    fg += m[i];
  }
  return fg;
}

std::pair<float, float> BackgroundModel::At(int x, int y) const {
  const std::size_t i =
      static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(x);
  if (count_[i] == 0) return {0.0f, 0.0f};
  const float sigma = count_[i] > 1 ? std::sqrt(m2_[i] / static_cast<float>(count_[i] - 1)) : 0;
  return {mean_[i] / units_per_m_, sigma / units_per_m_};
}

Expected<Plane> FitFloorPlane(const DepthImage& depth, const PinholeIntrinsics& intrinsics,
                              const MaskImage& mask, const FloorConfig& config) {
  const PinholeF k = PinholeF::From(intrinsics);
  std::vector<Eigen::Vector3f> pts;
  const int stride = std::max(1, config.sample_stride);
  const bool masked = !mask.empty();
  for (int y = 0; y < depth.height(); y += stride) {
    for (int x = 0; x < depth.width(); x += stride) {
      const std::uint16_t d = depth.raw(x, y);
      if (d == 0 || (masked && !mask(x, y))) continue;
      pts.push_back(BackProject(k, x, y, static_cast<float>(d) / depth.units_per_m));
    }
  }
  const std::size_t min_support = std::max<std::size_t>(30, pts.size() / 100);
  if (pts.size() < min_support) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("floor plane: only {} valid points to fit", pts.size()));
  }
  const float cos_tilt = std::cos(config.max_tilt_deg * std::numbers::pi_v<float> / 180.0f);
  std::mt19937_64 rng(config.seed);
  std::uniform_int_distribution<std::size_t> pick(0, pts.size() - 1);
  Plane best;
  std::size_t best_inliers = 0;
  for (int it = 0; it < config.iterations; ++it) {
    const Eigen::Vector3f& a = pts[pick(rng)];
    const Eigen::Vector3f& b = pts[pick(rng)];
    const Eigen::Vector3f& c = pts[pick(rng)];
    Eigen::Vector3f n = (b - a).cross(c - a);
    const float len = n.norm();
    if (len < 1e-9f) continue;
    n /= len;
    if (config.up_in_camera) {
      if (std::abs(n.dot(*config.up_in_camera)) < cos_tilt) continue;
    }
    const float d = -n.dot(a);
    std::size_t inliers = 0;
    for (const Eigen::Vector3f& p : pts) inliers += std::abs(n.dot(p) + d) < config.inlier_m;
    if (inliers > best_inliers) {
      best_inliers = inliers;
      best = {n, d};
    }
  }
  if (best_inliers < min_support) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("floor plane: the best plane has {} of {} points (needs {})",
                                 best_inliers, pts.size(), min_support));
  }
  // Least-squares refinement on the inliers (smallest eigenvector of their covariance).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (const Eigen::Vector3f& p : pts) {
    if (std::abs(best.Distance(p)) < config.inlier_m) {
      mean += p.cast<double>();
      ++n;
    }
  }
  mean /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3f& p : pts) {
    if (std::abs(best.Distance(p)) < config.inlier_m) {
      const Eigen::Vector3d q = p.cast<double>() - mean;
      cov += q * q.transpose();
    }
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3f normal = eig.eigenvectors().col(0).cast<float>();
  // Orient towards the camera (the origin is on the positive side).
  float d = -normal.dot(mean.cast<float>());
  if (d < 0) {
    normal = -normal;
    d = -d;
  }
  return Plane{normal, d};
}

std::int64_t RemovePlane(const DepthImage& depth, const PinholeIntrinsics& intrinsics,
                         const Plane& plane, float inlier_m, MaskImage& mask) {
  const PinholeF k = PinholeF::From(intrinsics);
  EnsureMask(depth, mask, 1);
  std::int64_t removed = 0;
  for (int y = 0; y < depth.height(); ++y) {
    for (int x = 0; x < depth.width(); ++x) {
      const std::uint16_t d = depth.raw(x, y);
      if (d == 0 || !mask(x, y)) continue;
      if (plane.Distance(BackProject(k, x, y, static_cast<float>(d) / depth.units_per_m)) <
          inlier_m) {
        mask(x, y) = 0;
        ++removed;
      }
    }
  }
  return removed;
}

int LabelPeople(const DepthImage& depth, const MaskImage& mask, const ComponentConfig& config,
                BodyIndexImage& body_index, ComponentScratch& s) {
  const int w = depth.width(), h = depth.height();
  const std::size_t n = depth.raw.size();
  s.label.assign(n, -1);
  s.sizes.clear();
  const float step = config.max_step_m * depth.units_per_m;
  const std::uint16_t* d = depth.raw.data();
  const std::uint8_t* m = mask.data();
  const auto fg = [&](std::size_t i) { return d[i] != 0 && m[i] != 0; };
  for (std::size_t seed = 0; seed < n; ++seed) {
    if (!fg(seed) || s.label[seed] >= 0) continue;
    const auto id = static_cast<std::int32_t>(s.sizes.size());
    std::int64_t size = 0;
    s.stack.clear();
    s.stack.push_back(static_cast<std::int32_t>(seed));
    s.label[seed] = id;
    while (!s.stack.empty()) {
      const auto i = static_cast<std::size_t>(s.stack.back());
      s.stack.pop_back();
      ++size;
      const int x = static_cast<int>(i % static_cast<std::size_t>(w));
      const int y = static_cast<int>(i / static_cast<std::size_t>(w));
      // The allowed step grows with depth (z^2 like the noise), normalised at 1 m.
      const float z = static_cast<float>(d[i]) / depth.units_per_m;
      const float limit = step * std::max(1.0f, z * z);
      const auto visit = [&](std::size_t j) {
        if (s.label[j] >= 0 || !fg(j)) return;
        if (std::abs(static_cast<float>(d[j]) - static_cast<float>(d[i])) > limit) return;
        s.label[j] = id;
        s.stack.push_back(static_cast<std::int32_t>(j));
      };
      if (x > 0) visit(i - 1);
      if (x + 1 < w) visit(i + 1);
      if (y > 0) visit(i - static_cast<std::size_t>(w));
      if (y + 1 < h) visit(i + static_cast<std::size_t>(w));
    }
    s.sizes.push_back(size);
  }
  // Rank components by size; the largest max_people of at least min_pixels become people 0, 1, ...
  std::vector<std::int32_t> order(s.sizes.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<std::int32_t>(i);
  std::sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) {
    return s.sizes[static_cast<std::size_t>(a)] > s.sizes[static_cast<std::size_t>(b)];
  });
  std::vector<std::uint8_t> person(s.sizes.size(), kBodyIndexNone);
  int people = 0;
  for (std::int32_t c : order) {
    if (people >= config.max_people || s.sizes[static_cast<std::size_t>(c)] < config.min_pixels) {
      break;
    }
    person[static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(people++);
  }
  body_index.Resize(w, h);
  std::uint8_t* out = body_index.data();
  for (std::size_t i = 0; i < n; ++i) {
    out[i] = s.label[i] >= 0 ? person[static_cast<std::size_t>(s.label[i])] : kBodyIndexNone;
  }
  return people;
}

void BodyIndexToMask(const BodyIndexImage& body_index, MaskImage& mask) {
  mask.Resize(body_index.width(), body_index.height());
  const std::uint8_t* b = body_index.data();
  std::uint8_t* m = mask.data();
  for (std::size_t i = 0; i < body_index.size(); ++i) {
    m[i] = b[i] == kBodyIndexNone ? 0 : static_cast<std::uint8_t>(b[i] + 1);
  }
}

}  // namespace telemesh::preprocess
