#include "telemesh/tracking/loop_closure.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "telemesh/tracking/model_view.hpp"

namespace telemesh::tracking {
namespace {

// The thumbnail: cell means of the grey level (or of depth without colour) on a 32 x 24 grid,
// zero mean and unit norm, so that the dot product of two is their normalised cross-correlation
// (the small-image place recognition of Klein and Murray 2008 and Glocker et al. 2015's
// keyframe encoding, without the randomised ferns).
template <typename Value>
void Thumbnail(int w, int h, Value&& value,
               std::array<float, kThumbnailWidth * kThumbnailHeight>& t) {
  std::array<float, kThumbnailWidth * kThumbnailHeight> sum{}, count{};
  for (int y = 0; y < h; ++y) {
    const int ty = y * kThumbnailHeight / h;
    for (int x = 0; x < w; ++x) {
      float v = 0;
      if (!value(x, y, v)) continue;
      const auto c = static_cast<std::size_t>(ty * kThumbnailWidth + x * kThumbnailWidth / w);
      sum[c] += v;
      count[c] += 1;
    }
  }
  double mean = 0;
  int cells = 0;
  for (std::size_t c = 0; c < t.size(); ++c) {
    t[c] = count[c] > 0 ? sum[c] / count[c] : 0.0f;
    if (count[c] > 0) {
      mean += t[c];
      ++cells;
    }
  }
  mean = cells > 0 ? mean / cells : 0;
  double norm = 0;
  for (std::size_t c = 0; c < t.size(); ++c) {
    t[c] = count[c] > 0 ? static_cast<float>(t[c] - mean) : 0.0f;
    norm += static_cast<double>(t[c]) * t[c];
  }
  const float inv = norm > 0 ? static_cast<float>(1.0 / std::sqrt(norm)) : 0.0f;
  for (float& v : t) v *= inv;
}

PinholeIntrinsics Half(const PinholeIntrinsics& K) {
  PinholeIntrinsics k = K;
  k.width = K.width / 2;
  k.height = K.height / 2;
  k.fx = K.fx / 2;
  k.fy = K.fy / 2;
  k.cx = (K.cx + 0.5) / 2 - 0.5;
  k.cy = (K.cy + 0.5) / 2 - 0.5;
  return k;
}

}  // namespace

LoopDetector::LoopDetector(const LoopClosureConfig& config, const Parallel& pool)
    : config_(config), pool_(&pool), tracker_(config.tracking, pool) {}

bool LoopDetector::ShouldAdd(const Transform3d& T_world_cam) const {
  if (keyframes_.empty()) return true;
  const Transform3d& last = keyframes_.back().T_world_added;
  return TranslationDistance(last, T_world_cam) >= config_.keyframe_translation_m ||
         RotationAngleRad(last, T_world_cam) >=
             config_.keyframe_rotation_deg * std::numbers::pi / 180.0;
}

int LoopDetector::Add(ImageView<const float> depth_m, ImageView<const Rgb8> color,
                      const PinholeIntrinsics& K, const Transform3d& T_world_cam) {
  K_half_ = Half(K);
  Keyframe& k = keyframes_.emplace_back();
  k.T_world_added = T_world_cam;
  const bool with_color = color.width() == depth_m.width() && color.height() == depth_m.height();
  if (with_color) {
    Thumbnail(
        color.width(), color.height(),
        [&](int x, int y, float& v) {
          v = Intensity(color(x, y));
          return true;
        },
        k.thumbnail);
  } else {
    Thumbnail(
        depth_m.width(), depth_m.height(),
        [&](int x, int y, float& v) {
          v = depth_m(x, y);
          return v > 0;
        },
        k.thumbnail);
  }
  // Half-resolution copies for verification: depth as the mean of the 2x2 block's pixels on its
  // first valid pixel's surface (within 3 %), colour as the block mean.
  const int w = K_half_.width, h = K_half_.height;
  k.depth_m.Resize(w, h);
  if (with_color) k.color.Resize(w, h);
  pool_->For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < w; ++x) {
        const float v[4] = {depth_m(2 * x, 2 * y), depth_m(2 * x + 1, 2 * y),
                            depth_m(2 * x, 2 * y + 1), depth_m(2 * x + 1, 2 * y + 1)};
        float ref = 0, sum = 0;
        int n = 0;
        for (float d : v)
          if (d > 0 && ref == 0) ref = d;
        for (float d : v)
          if (d > 0 && std::abs(d - ref) < 0.03f * ref) {
            sum += d;
            ++n;
          }
        k.depth_m(x, y) = n > 0 ? sum / static_cast<float>(n) : 0.0f;
        if (!with_color) continue;
        int r = 0, g = 0, b = 0;
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) {
            const Rgb8 c = color(2 * x + dx, 2 * y + dy);
            r += c.r;
            g += c.g;
            b += c.b;
          }
        k.color(x, y) = {static_cast<std::uint8_t>(r / 4), static_cast<std::uint8_t>(g / 4),
                         static_cast<std::uint8_t>(b / 4)};
      }
    }
  });
  return static_cast<int>(keyframes_.size()) - 1;
}

float LoopDetector::Similarity(int a, int b) const {
  const auto& ta = keyframes_[static_cast<std::size_t>(a)].thumbnail;
  const auto& tb = keyframes_[static_cast<std::size_t>(b)].thumbnail;
  float s = 0;
  for (std::size_t i = 0; i < ta.size(); ++i) s += ta[i] * tb[i];
  return s;
}

std::optional<LoopMatch> LoopDetector::Detect(int query, const TrackingInput& frame,
                                              std::span<const Transform3d> T_world_kf) {
  candidates_.clear();
  stats_ = Stats{};
  const auto q = static_cast<std::size_t>(query);
  if (q >= keyframes_.size() || T_world_kf.size() < keyframes_.size() ||
      q < config_.min_keyframe_gap)
    return std::nullopt;
  const double max_angle = config_.search_angle_deg * std::numbers::pi / 180.0;
  for (std::size_t j = 0; j + config_.min_keyframe_gap <= q; ++j) {
    if (TranslationDistance(T_world_kf[j], T_world_kf[q]) > config_.search_radius_m ||
        RotationAngleRad(T_world_kf[j], T_world_kf[q]) > max_angle)
      continue;
    ++stats_.near;
    const float s = Similarity(static_cast<int>(j), query);
    stats_.best_similarity = std::max(stats_.best_similarity, s);
    if (s >= config_.min_similarity) candidates_.emplace_back(s, static_cast<int>(j));
  }
  std::sort(candidates_.begin(), candidates_.end(),
            [](const auto& a, const auto& b) { return a.first > b.first; });
  stats_.similar = candidates_.size();
  if (candidates_.size() > config_.max_candidates) candidates_.resize(config_.max_candidates);
  std::optional<LoopMatch> best;
  for (const auto& [similarity, j] : candidates_) {
    const Keyframe& k = keyframes_[static_cast<std::size_t>(j)];
    const Transform3d& T_world_match = T_world_kf[static_cast<std::size_t>(j)];
    ModelViewFromFrame(k.depth_m.view(), k.color.view(), K_half_, T_world_match, *pool_, view_, 1);
    TrackResult r = tracker_.Track(frame, view_, T_world_kf[q]);
    if (r.inlier_ratio > stats_.best_track.inlier_ratio) stats_.best_track = r;
    if (!r.ok || r.inlier_ratio < config_.min_inlier_ratio ||
        r.rms_geometric_m > config_.max_rms_geometric_m)
      continue;
    if (best && best->track.inlier_ratio >= r.inlier_ratio) continue;
    LoopMatch m;
    m.query = query;
    m.match = j;
    m.similarity = similarity;
    m.T_match_query = T_world_match.Inverse() * r.T_world_cam;
    m.track = std::move(r);
    best = std::move(m);
  }
  return best;
}

}  // namespace telemesh::tracking
