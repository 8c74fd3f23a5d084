// Adaptive quality for a live stream (seed 002 picks its voxel step by bandwidth): a ladder of
// tiers from best to smallest, and the controller that picks which tiers the sender encodes.
// The sender encodes at most two tiers per frame: the best one that its bitrate cap and its own
// uplink hold and that some viewer takes, and the next smaller one for the viewers whose links
// do not hold it. Each viewer then gets the best encoded tier its link holds (the relay decides,
// docs/relay.md).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::pipeline {

// One rung of the ladder. Tier 0 is the best.
struct StreamTier {
  std::string name;                  // "high", "medium", ...
  float voxel_m = 0.01f;             // the reconstruction's voxel size
  std::size_t target_triangles = 0;  // decimate to this many (meshoptimizer); 0 = keep all
  int position_bits = 14;            // geometry quantization per axis
  bool texture = true;               // views texture (else per-vertex colour)
  int jpeg_quality = 75;             // texture crops
  int texture_scale = 1;             // texture crops downsampled by this factor (1, 2 or 4)
};

// The default ladder (docs/streaming.md has their sizes): high, 5 mm with full-resolution crops;
// medium, 1 cm with half-resolution crops; low, 5 mm decimated to 4000 triangles with
// quarter-resolution crops (about 22 KB per frame of a person: 5.3 Mbit/s at 30 fps); minimal, 1 cm
// decimated to 1500 triangles. Decimation is vertex clustering (the live budget).
std::vector<StreamTier> DefaultTiers();
// Parses "high,medium" (names from DefaultTiers, in ladder order) into that sub-ladder;
// kInvalidArgument naming the unknown name and the choices.
Expected<std::vector<StreamTier>> ParseTiers(std::string_view names);

// What the controller sees each frame.
struct TierFeedback {
  double uplink_kbps = 0;        // the sender's measured throughput to the relay (0 = unknown)
  std::size_t queued_bytes = 0;  // bytes waiting in the sender's send queue
  std::optional<std::uint32_t> wanted_tier;  // best tier any viewer takes (relay stats)
  // What getting each frame set costs the sender's thread before the tiers (a live simulator's
  // render, say), in ms: it comes out of the frame's time budget.
  double source_ms = 0;
};

struct TierControllerConfig {
  double max_kbps = 0;                        // the stream's cap (--max-bitrate); 0 = none
  double fps = 30;                            // frame rate the sizes are converted at
  double headroom = 0.85;                     // use at most this share of the cap and of the uplink
  std::size_t max_queued_bytes = 256u << 10;  // more queued than this: step down at once
  // Frames of comfort (at most half of max_queued_bytes queued: the frame being sent, say) before
  // trying a better tier.
  int up_after_frames = 60;
  // The sender's own time: the best tier encoded must take at most this share of a frame period
  // (1000 / fps ms), less the source's time (TierFeedback::source_ms), alone, and the next tier is
  // added only when both fit, as learnt from their reconstruction and encode times; 0 = no limit.
  double time_share = 0.9;
};

// Picks the tiers to encode. Sizes and times are learnt per tier from what was encoded (exponential
// averages of bytes and milliseconds per frame; a tier's first two frames are warm-up and do not
// count for time); a tier never encoded yet is assumed 2.5x the size of the next smaller one that
// was, and to fit in time.
class TierController {
 public:
  TierController(std::size_t num_tiers, const TierControllerConfig& config);

  // The tiers to encode this frame: 1 or 2 indices, best first (one when the time allows no more,
  // or at the end of the ladder).
  std::vector<std::uint32_t> Choose(const TierFeedback& feedback);
  // Bytes one frame of `tier` took once encoded, and the milliseconds its reconstruction, texture
  // and encode took.
  void Observe(std::uint32_t tier, std::size_t bytes, double ms = 0);
  // The best tier the cap and the uplink hold now.
  std::uint32_t best() const { return best_; }
  // Learnt size of a tier in bytes per frame (0 = not learnt yet).
  double bytes_per_frame(std::uint32_t tier) const { return bytes_[tier]; }
  double ms_per_frame(std::uint32_t tier) const { return ms_[tier]; }

 private:
  double EstimatedKbps(std::uint32_t tier) const;
  // Time of encoding `tier` and the next one together (what Choose would pick with it first).
  double PairMs(std::uint32_t tier) const;
  std::size_t num_tiers_;
  TierControllerConfig config_;
  static constexpr int kWarmupFrames = 2;
  std::vector<double> bytes_, ms_;
  std::vector<int> observed_;
  std::uint32_t best_ = 0;
  int comfortable_frames_ = 0;
  // The best throughput the uplink has shown lately (decays by half in about 700 frames): a link
  // that carried a better tier before may take it again at once, not only twice today's rate.
  double peak_uplink_kbps_ = 0;
};

}  // namespace telemesh::pipeline
