// Keyframes for relocalisation: ModelView snapshots with their poses, added when the camera has
// moved far enough from every stored one, the oldest replaced when the store is full.
#pragma once

#include <cstddef>
#include <vector>

#include "telemesh/core/transform.hpp"
#include "telemesh/tracking/model_view.hpp"

namespace telemesh::tracking {

struct KeyframeConfig {
  double min_translation_m = 0.2;  // a new keyframe is this far ...
  double min_rotation_deg = 15.0;  // ... or turned this much from every stored one
  std::size_t capacity = 32;
  // Distance between poses for ordering: |dt| + rotation_m_per_rad * angle.
  double rotation_m_per_rad = 0.5;
};

// Thread-safety: none (one scan's tracking loop owns it).
class KeyframeStore {
 public:
  explicit KeyframeStore(const KeyframeConfig& config = {}) : config_(config) {}

  std::size_t size() const { return views_.size(); }
  // Slot i (0 <= i < size()); its pose is view.T_world_ref.
  const ModelView& operator[](std::size_t i) const { return views_[i]; }

  // Whether a view at T_world_cam would be a new keyframe (far from every stored one).
  bool ShouldAdd(const Transform3d& T_world_cam) const;
  // Copies `view` into a slot (reusing the oldest slot's buffers when full); returns the slot.
  std::size_t Add(const ModelView& view);
  // Fills `out` with at most n slots, nearest to T_world_cam first.
  void Nearest(const Transform3d& T_world_cam, std::size_t n, std::vector<std::size_t>& out) const;
  // Forgets every keyframe (their poses are stale after a loop closure moved the map).
  void Clear() {
    views_.clear();
    next_ = 0;
  }
  // The ordering distance of Nearest.
  double Distance(const Transform3d& a, const Transform3d& b) const;

 private:
  KeyframeConfig config_;
  std::vector<ModelView> views_;
  std::size_t next_ = 0;  // slot replaced next when full
};

}  // namespace telemesh::tracking
