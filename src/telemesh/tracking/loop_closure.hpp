// Loop detection for room scanning: keyframes kept with a small depth and colour copy and an
// appearance thumbnail; a new keyframe looks for an older one whose pose (by the current
// estimate) is near and whose thumbnail looks alike, and verifies the revisit geometrically by
// tracking itself against that keyframe with the RGB-D tracker. A verified revisit is a loop edge
// for the pose graph (pose_graph.hpp).
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <span>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/tracking/rgbd_tracker.hpp"

namespace telemesh::tracking {

inline constexpr int kThumbnailWidth = 32, kThumbnailHeight = 24;

struct LoopClosureConfig {
  // A loop keyframe is added when the camera is this far (or turned this much) from the last one.
  double keyframe_translation_m = 0.25;
  double keyframe_rotation_deg = 20.0;
  // Candidates: at least min_keyframe_gap keyframes older than the new one (not the recent past),
  // their estimated pose within search_radius_m and search_angle_deg of the new one's.
  std::size_t min_keyframe_gap = 8;
  double search_radius_m = 1.0;
  double search_angle_deg = 35.0;
  std::size_t max_candidates = 3;  // most similar first
  // Appearance: zero-mean normalised cross-correlation of the thumbnails (grey level, or depth
  // without colour) at least this.
  float min_similarity = 0.5f;
  // Geometric verification on the keyframe's half-resolution copy, stricter than tracking's loss
  // checks: a loop edge that is wrong bends the whole map.
  // (Measured on the simulated D435 room: true revisits pair 45-51 % of the pixels at 12-13 mm RMS;
  // its depth noise is 3 cm at 3 m.)
  double min_inlier_ratio = 0.4;
  double max_rms_geometric_m = 0.016;
  TrackingConfig tracking;  // the verification tracker's settings (loss limits above win)
};

// A verified revisit: keyframe `query` seen from keyframe `match`, T_match_query measured.
struct LoopMatch {
  int query = -1, match = -1;
  Transform3d T_match_query;
  float similarity = 0;
  TrackResult track;
};

// Thread-safety: none; pixel loops run on `pool`, which must outlive the detector.
class LoopDetector {
 public:
  LoopDetector(const LoopClosureConfig& config, const Parallel& pool);
  const LoopClosureConfig& config() const { return config_; }
  std::size_t size() const { return keyframes_.size(); }

  // Whether a frame at T_world_cam would be a new keyframe (far from the last one added).
  bool ShouldAdd(const Transform3d& T_world_cam) const;
  // Stores keyframe size() from the frame's depth in metres and colour (registered, may be empty),
  // taken with intrinsics K (frame size) at T_world_cam; returns its id.
  int Add(ImageView<const float> depth_m, ImageView<const Rgb8> color, const PinholeIntrinsics& K,
          const Transform3d& T_world_cam);
  // Looks for a revisit of keyframe `query` (the frame `frame` just added) among the older
  // keyframes, with T_world_kf the current pose estimate of every keyframe (size() entries).
  std::optional<LoopMatch> Detect(int query, const TrackingInput& frame,
                                  std::span<const Transform3d> T_world_kf);
  // What the last Detect saw: keyframes near enough, of those the ones that looked alike, and the
  // best verification's result (inlier ratio 0 when none ran).
  struct Stats {
    std::size_t near = 0, similar = 0;
    float best_similarity = -1;
    TrackResult best_track;
  };
  const Stats& last_stats() const { return stats_; }
  // The appearance similarity of two keyframes' thumbnails, in [-1, 1].
  float Similarity(int a, int b) const;

 private:
  struct Keyframe {
    Transform3d T_world_added;
    std::array<float, kThumbnailWidth * kThumbnailHeight> thumbnail{};
    Image<float> depth_m;  // half resolution
    ColorImage color;      // half resolution, or empty
  };
  LoopClosureConfig config_;
  const Parallel* pool_;
  RgbdTracker tracker_;
  PinholeIntrinsics K_half_;
  std::vector<Keyframe> keyframes_;
  std::vector<std::pair<float, int>> candidates_;
  ModelView view_;
  Stats stats_;
};

}  // namespace telemesh::tracking
