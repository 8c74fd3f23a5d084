#include "telemesh/fleet/ground.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace telemesh::fleet {
namespace {

using Eigen::Vector3f;

constexpr std::uint8_t kFitted = 1, kAccepted = 2, kWeak = 4;

// A monotonic stand-in for atan2 in [0, 4) (the "diamond angle"): no trigonometry per point. Its
// columns are up to twice as wide at 45 degrees as at 0; only the grouping depends on it.
float DiamondAngle(float x, float y) {
  const float s = std::abs(x) + std::abs(y);
  if (s == 0.0f) return 0.0f;
  if (y >= 0) return x >= 0 ? y / s : 1.0f - x / s;
  return x < 0 ? 2.0f - y / s : 3.0f + x / s;
}

// Least-squares plane z = a x + b y + c from accumulated sums (x, y relative to the patch centre).
struct PlaneSums {
  double n = 0, x = 0, y = 0, z = 0, xx = 0, xy = 0, yy = 0, xz = 0, yz = 0;
  void Add(double px, double py, double pz) {
    n += 1;
    x += px;
    y += py;
    z += pz;
    xx += px * px;
    xy += px * py;
    yy += py * py;
    xz += px * pz;
    yz += py * pz;
  }
  // False when the points are fewer than 3 or (nearly) collinear in x-y: the slope is unknown.
  bool Solve(float& a, float& b, float& c) const {
    if (n < 3) return false;
    const double mx = x / n, my = y / n, mz = z / n;
    const double cxx = xx / n - mx * mx, cyy = yy / n - my * my, cxy = xy / n - mx * my;
    const double cxz = xz / n - mx * mz, cyz = yz / n - my * mz;
    const double det = cxx * cyy - cxy * cxy, tr = cxx + cyy;
    if (!(det > 1e-3 * tr * tr) || tr < 1e-6) return false;
    const double sa = (cyy * cxz - cxy * cyz) / det, sb = (cxx * cyz - cxy * cxz) / det;
    a = static_cast<float>(sa);
    b = static_cast<float>(sb);
    c = static_cast<float>(mz - sa * mx - sb * my);
    return true;
  }
};

}  // namespace

void GroundSegmenter::Segment(std::span<const Vector3f> points, std::vector<std::uint8_t>& labels,
                              std::span<const float> azimuth_deg) {
  labels.assign(points.size(), kNonGroundLabel);
  if (points.empty()) return;
  if (config_.method == GroundMethod::kVerticalLine) {
    VerticalLine(points,
                 azimuth_deg.size() == points.size() ? azimuth_deg : std::span<const float>(),
                 labels);
  } else {
    PatchPlanes(points, labels);
  }
}

// Seed 003 Algorithm 1 (the vertical-line method of its ref. [37]). Where the pseudo-code is
// silent: a vertical line is one azimuth column sorted by horizontal distance; a start-ground point
// is the next point within start_height_m (+ the slope allowance over the distance) of the last
// ground height (ground_z_m at the origin before any); the run goes on while each point rises or
// falls from the previous ground point by at most tan(max_slope) * distance + step_noise_m; the
// first point that does not is the threshold point, labelled non-ground, and the search for the
// next start-ground point begins after it.
void GroundSegmenter::VerticalLine(std::span<const Vector3f> points,
                                   std::span<const float> azimuth_deg,
                                   std::vector<std::uint8_t>& labels) {
  const VerticalLineConfig& vc = config_.vertical_line;
  const int cols = std::max(1, vc.columns);
  const std::size_t n = points.size();
  const float max_r2 = config_.max_range_m > 0 ? config_.max_range_m * config_.max_range_m
                                               : std::numeric_limits<float>::infinity();
  key_.resize(n);
  range_.resize(n);
  order_.resize(n);
  offset_.assign(static_cast<std::size_t>(cols) + 1, 0);
  const float per_deg = static_cast<float>(cols) / 360.0f,
              per_dia = static_cast<float>(cols) / 4.0f;
  for (std::size_t i = 0; i < n; ++i) {
    const Vector3f& p = points[i];
    const float r2 = p.x() * p.x() + p.y() * p.y();
    if (!(r2 <= max_r2)) {
      key_[i] = -1;
      continue;
    }
    range_[i] = std::sqrt(r2);
    int k = azimuth_deg.empty() ? static_cast<int>(DiamondAngle(p.x(), p.y()) * per_dia)
                                : static_cast<int>(std::floor(azimuth_deg[i] * per_deg));
    k %= cols;
    if (k < 0) k += cols;
    key_[i] = k;
    ++offset_[static_cast<std::size_t>(k) + 1];
  }
  for (int k = 0; k < cols; ++k) offset_[k + 1] += offset_[k];
  queue_.assign(offset_.begin(), offset_.end() - 1);  // the fill cursor of each column
  for (std::size_t i = 0; i < n; ++i) {
    if (key_[i] >= 0)
      order_[static_cast<std::size_t>(queue_[key_[i]]++)] = static_cast<std::int32_t>(i);
  }
  const float tan_slope = std::tan(vc.max_slope_deg * std::numbers::pi_v<float> / 180.0f);
  for (int k = 0; k < cols; ++k) {
    std::int32_t* line = order_.data() + offset_[k];
    const std::int32_t m = offset_[k + 1] - offset_[k];
    // A vertical line holds about one point per ring: insertion sort by horizontal distance.
    for (std::int32_t a = 1; a < m; ++a) {
      const std::int32_t v = line[a];
      const float r = range_[v];
      std::int32_t b = a;
      for (; b > 0 && range_[line[b - 1]] > r; --b) line[b] = line[b - 1];
      line[b] = v;
    }
    float z_ref = config_.ground_z_m, r_ref = 0;
    std::int32_t j = 0;
    while (j < m) {  // WHILE NOT (all points in the vertical line are labelled)
      // Assign a start-ground point.
      const std::int32_t s = line[j++];
      const float zs = points[s].z(), rs = range_[s];
      if (std::abs(zs - z_ref) > vc.start_height_m + tan_slope * (rs - r_ref)) continue;
      labels[s] = kGroundLabel;
      z_ref = zs;
      r_ref = rs;
      // Find a threshold point; assign the run before it as ground.
      while (j < m) {
        const std::int32_t q = line[j++];
        const float zq = points[q].z(), rq = range_[q];
        if (std::abs(zq - z_ref) > tan_slope * (rq - r_ref) + vc.step_noise_m) break;
        labels[q] = kGroundLabel;
        z_ref = zq;
        r_ref = rq;
      }
    }
  }
}

// Plane per square patch, then region-wise acceptance (in the spirit of Patchwork, Lim et al.
// 2021: seeds near the lowest points, a fitted plane per bin, uprightness and elevation tests; on a
// square grid instead of concentric zones so that clouds with no sensor at the centre work too).
void GroundSegmenter::PatchPlanes(std::span<const Vector3f> points,
                                  std::vector<std::uint8_t>& labels) {
  const PatchPlanesConfig& pc = config_.patch;
  const std::size_t n = points.size();
  const float max_r2 = config_.max_range_m > 0 ? config_.max_range_m * config_.max_range_m
                                               : std::numeric_limits<float>::infinity();
  float x0 = std::numeric_limits<float>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const Vector3f& p : points) {
    if (!(p.x() * p.x() + p.y() * p.y() <= max_r2) || !std::isfinite(p.z())) continue;
    x0 = std::min(x0, p.x());
    x1 = std::max(x1, p.x());
    y0 = std::min(y0, p.y());
    y1 = std::max(y1, p.y());
  }
  if (!(x0 <= x1)) return;
  float cell = std::max(pc.cell_m, 1e-3f);
  constexpr double kMaxCells = 4e6;  // a larger cloud gets larger patches
  const double want = (static_cast<double>(x1 - x0) / cell + 1) * ((y1 - y0) / cell + 1);
  if (want > kMaxCells) cell *= static_cast<float>(std::sqrt(want / kMaxCells) * 1.01);
  const int nx = static_cast<int>((x1 - x0) / cell) + 1,
            ny = static_cast<int>((y1 - y0) / cell) + 1;
  const std::size_t cells = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  key_.resize(n);
  order_.resize(n);
  offset_.assign(cells + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const Vector3f& p = points[i];
    if (!(p.x() * p.x() + p.y() * p.y() <= max_r2) || !std::isfinite(p.z())) {
      key_[i] = -1;
      continue;
    }
    const int ix = std::min(nx - 1, static_cast<int>((p.x() - x0) / cell));
    const int iy = std::min(ny - 1, static_cast<int>((p.y() - y0) / cell));
    key_[i] = iy * nx + ix;
    ++offset_[static_cast<std::size_t>(key_[i]) + 1];
  }
  for (std::size_t k = 0; k < cells; ++k) offset_[k + 1] += offset_[k];
  queue_.assign(offset_.begin(), offset_.end() - 1);
  for (std::size_t i = 0; i < n; ++i) {
    if (key_[i] >= 0)
      order_[static_cast<std::size_t>(queue_[key_[i]]++)] = static_cast<std::int32_t>(i);
  }
  patches_.assign(cells, Patch{});
  auto centre_x = [&](std::size_t k) { return x0 + (static_cast<float>(k % nx) + 0.5f) * cell; };
  auto centre_y = [&](std::size_t k) { return y0 + (static_cast<float>(k / nx) + 0.5f) * cell; };

  // Per patch: seeds near the low height, a plane, refits to the inliers.
  for (std::size_t k = 0; k < cells; ++k) {
    const std::int32_t b = offset_[k], e = offset_[k + 1];
    if (b == e) continue;
    Patch& P = patches_[k];
    const float cx = centre_x(k), cy = centre_y(k);
    // The low height: the second lowest point where there are four or more (one stray low return
    // does not set it).
    float lo1 = std::numeric_limits<float>::infinity(), lo2 = lo1;
    for (std::int32_t j = b; j < e; ++j) {
      const float z = points[order_[j]].z();
      if (z < lo1) {
        lo2 = lo1;
        lo1 = z;
      } else if (z < lo2) {
        lo2 = z;
      }
    }
    P.low = e - b >= 4 ? lo2 : lo1;
    PlaneSums s;
    for (std::int32_t j = b; j < e; ++j) {
      const Vector3f& p = points[order_[j]];
      if (p.z() < P.low + pc.seed_band_m) s.Add(p.x() - cx, p.y() - cy, p.z());
    }
    P.inliers = static_cast<std::int32_t>(s.n);
    if (!s.Solve(P.a, P.b, P.c)) {
      // Too few or collinear points (far rings): the level is known, the slope comes from the
      // neighbour that reaches it.
      P.a = P.b = 0;
      P.c = static_cast<float>(s.z / std::max(1.0, s.n));
      P.state = kWeak;
      continue;
    }
    for (int it = 0; it < pc.iterations; ++it) {
      PlaneSums r;
      for (std::int32_t j = b; j < e; ++j) {
        const Vector3f& p = points[order_[j]];
        const float dx = p.x() - cx, dy = p.y() - cy;
        if (std::abs(p.z() - (P.a * dx + P.b * dy + P.c)) < pc.fit_band_m) r.Add(dx, dy, p.z());
      }
      float a = 0, bb = 0, c = 0;
      if (!r.Solve(a, bb, c)) break;
      P.a = a;
      P.b = bb;
      P.c = c;
      P.inliers = static_cast<std::int32_t>(r.n);
    }
    // Uprightness: the plane's normal within ~30 degrees of up.
    if (1.0f / std::sqrt(1.0f + P.a * P.a + P.b * P.b) >= pc.min_normal_z) P.state = kFitted;
  }

  // Start patches.
  queue_.clear();
  if (pc.start_at_origin) {
    for (std::size_t k = 0; k < cells; ++k) {
      Patch& P = patches_[k];
      const float cx = centre_x(k), cy = centre_y(k);
      if ((P.state & kFitted) && P.inliers >= pc.min_start_points &&
          cx * cx + cy * cy <= pc.start_radius_m * pc.start_radius_m &&
          std::abs(P.c - config_.ground_z_m) < pc.start_height_m) {
        P.state |= kAccepted;
        queue_.push_back(static_cast<std::int32_t>(k));
      }
    }
  }
  if (queue_.empty()) {
    std::size_t best = cells;
    for (std::size_t k = 0; k < cells; ++k) {
      const Patch& P = patches_[k];
      if ((P.state & kFitted) && P.inliers >= pc.min_start_points &&
          (best == cells || P.c < patches_[best].c)) {
        best = k;
      }
    }
    if (best == cells) return;
    patches_[best].state |= kAccepted;
    queue_.push_back(static_cast<std::int32_t>(best));
  }
  // Region-wise growth: a neighbour joins when its plane meets ours at the common edge.
  const float half = 0.5f * cell;
  for (std::size_t head = 0; head < queue_.size(); ++head) {
    const std::int32_t ka = queue_[head];
    const Patch A = patches_[static_cast<std::size_t>(ka)];
    const int ax = ka % nx, ay = ka / nx;
    constexpr int kDx[4] = {1, -1, 0, 0}, kDy[4] = {0, 0, 1, -1};
    for (int d = 0; d < 4; ++d) {
      const int bx = ax + kDx[d], by = ay + kDy[d];
      if (bx < 0 || by < 0 || bx >= nx || by >= ny) continue;
      const std::size_t kb = static_cast<std::size_t>(by) * static_cast<std::size_t>(nx) +
                             static_cast<std::size_t>(bx);
      Patch& B = patches_[kb];
      if (B.state & kAccepted) continue;
      const float ex = half * static_cast<float>(kDx[d]), ey = half * static_cast<float>(kDy[d]);
      const float z_edge = A.a * ex + A.b * ey + A.c;
      if (offset_[kb] == offset_[kb + 1]) {  // empty: carry A's plane across, a few patches at most
        if (A.gap >= pc.empty_gap_cells) continue;
        B.a = A.a;
        B.b = A.b;
        B.c = z_edge + A.a * ex + A.b * ey;
        B.gap = static_cast<std::uint8_t>(A.gap + 1);
        B.state = kAccepted;
        queue_.push_back(static_cast<std::int32_t>(kb));
        continue;
      }
      float a = B.a, b = B.b;
      if (B.state & kWeak) {
        a = A.a;
        b = A.b;
      } else if (!(B.state & kFitted) ||
                 std::abs(A.a - B.a) + std::abs(A.b - B.b) > pc.max_slope_change) {
        continue;
      }
      // Weak patches: B.c is their seeds' mean height at about the centre.
      if (std::abs(z_edge - (B.c - a * ex - b * ey)) > pc.max_edge_step_m) continue;
      B.a = a;
      B.b = b;
      B.state = static_cast<std::uint8_t>(B.state | kAccepted);
      queue_.push_back(static_cast<std::int32_t>(kb));
    }
  }

  occupied_ = accepted_ = 0;
  for (std::size_t k = 0; k < cells; ++k) {
    if (offset_[k] == offset_[k + 1]) continue;
    ++occupied_;
    accepted_ += (patches_[k].state & kAccepted) != 0;
  }
  // Labels: against the patch's own plane where it was accepted, else against the mean of its
  // accepted neighbours' planes (a patch whose low points are a car roof may still hold ground).
  for (std::size_t k = 0; k < cells; ++k) {
    const std::int32_t b = offset_[k], e = offset_[k + 1];
    if (b == e) continue;
    const Patch& P = patches_[k];
    const float cx = centre_x(k), cy = centre_y(k);
    if (P.state & kAccepted) {
      for (std::int32_t j = b; j < e; ++j) {
        const std::int32_t i = order_[j];
        const Vector3f& p = points[i];
        const float dz = p.z() - (P.a * (p.x() - cx) + P.b * (p.y() - cy) + P.c);
        if (dz < pc.ground_band_m && dz > -pc.below_m) labels[i] = kGroundLabel;
      }
      continue;
    }
    // Mean of the neighbours' planes, as one plane about this patch's centre.
    const int ax = static_cast<int>(k % nx), ay = static_cast<int>(k / nx);
    float sa = 0, sb = 0, sc = 0;
    int count = 0;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int bx = ax + dx, by = ay + dy;
        if ((dx == 0 && dy == 0) || bx < 0 || by < 0 || bx >= nx || by >= ny) continue;
        const Patch& N = patches_[static_cast<std::size_t>(by) * static_cast<std::size_t>(nx) +
                                  static_cast<std::size_t>(bx)];
        if (!(N.state & kAccepted)) continue;
        sa += N.a;
        sb += N.b;
        sc += N.c - N.a * static_cast<float>(dx) * cell - N.b * static_cast<float>(dy) * cell;
        ++count;
      }
    }
    if (count == 0) continue;
    const float inv = 1.0f / static_cast<float>(count);
    sa *= inv;
    sb *= inv;
    sc *= inv;
    for (std::int32_t j = b; j < e; ++j) {
      const std::int32_t i = order_[j];
      const Vector3f& p = points[i];
      const float dz = p.z() - (sa * (p.x() - cx) + sb * (p.y() - cy) + sc);
      if (dz < pc.ground_band_m && dz > -pc.below_m) labels[i] = kGroundLabel;
    }
  }
}

PatchPlanesConfig AirbornePatchConfig() {
  PatchPlanesConfig p;
  p.cell_m = 3.0f;
  p.seed_band_m = 0.5f;
  p.fit_band_m = 0.2f;
  p.ground_band_m = 0.3f;
  p.below_m = 1.0f;
  p.min_normal_z = 0.7f;
  p.max_edge_step_m = 2.0f;
  p.max_slope_change = 0.6f;
  p.start_at_origin = false;
  p.min_start_points = 4;
  return p;
}

GroundScore ScoreGround(std::span<const std::uint8_t> predicted,
                        std::span<const std::uint8_t> truth, std::uint8_t truth_ground) {
  GroundScore s;
  const std::size_t n = std::min(predicted.size(), truth.size());
  s.points = n;
  for (std::size_t i = 0; i < n; ++i) {
    const bool p = predicted[i] == kGroundLabel, t = truth[i] == truth_ground;
    s.true_pos += p && t;
    s.false_pos += p && !t;
    s.false_neg += !p && t;
  }
  const double tp = static_cast<double>(s.true_pos);
  s.precision = s.true_pos + s.false_pos > 0 ? tp / (tp + static_cast<double>(s.false_pos)) : 0.0;
  s.recall = s.true_pos + s.false_neg > 0 ? tp / (tp + static_cast<double>(s.false_neg)) : 0.0;
  s.f1 = s.precision + s.recall > 0 ? 2 * s.precision * s.recall / (s.precision + s.recall) : 0.0;
  return s;
}

}  // namespace telemesh::fleet
