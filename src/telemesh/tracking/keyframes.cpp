#include "telemesh/tracking/keyframes.hpp"

#include <algorithm>
#include <numbers>
#include <utility>

namespace telemesh::tracking {

double KeyframeStore::Distance(const Transform3d& a, const Transform3d& b) const {
  return TranslationDistance(a, b) + config_.rotation_m_per_rad * RotationAngleRad(a, b);
}

bool KeyframeStore::ShouldAdd(const Transform3d& T_world_cam) const {
  const double min_rot = config_.min_rotation_deg * std::numbers::pi / 180.0;
  for (const ModelView& v : views_) {
    if (TranslationDistance(v.T_world_ref, T_world_cam) < config_.min_translation_m &&
        RotationAngleRad(v.T_world_ref, T_world_cam) < min_rot)
      return false;
  }
  return config_.capacity > 0;
}

std::size_t KeyframeStore::Add(const ModelView& view) {
  if (views_.size() < config_.capacity) {
    views_.push_back(view);
    return views_.size() - 1;
  }
  const std::size_t slot = next_;
  next_ = (next_ + 1) % config_.capacity;
  views_[slot] = view;  // copy assignment reuses the slot's pixel buffers
  return slot;
}

void KeyframeStore::Nearest(const Transform3d& T_world_cam, std::size_t n,
                            std::vector<std::size_t>& out) const {
  std::vector<std::pair<double, std::size_t>> d;
  d.reserve(views_.size());
  for (std::size_t i = 0; i < views_.size(); ++i)
    d.emplace_back(Distance(views_[i].T_world_ref, T_world_cam), i);
  std::sort(d.begin(), d.end());
  out.clear();
  for (std::size_t i = 0; i < d.size() && i < n; ++i) out.push_back(d[i].second);
}

}  // namespace telemesh::tracking
