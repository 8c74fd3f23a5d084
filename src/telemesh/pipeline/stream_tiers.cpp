#include "telemesh/pipeline/stream_tiers.hpp"

#include <algorithm>

#include <fmt/format.h>

namespace telemesh::pipeline {

std::vector<StreamTier> DefaultTiers() {
  return {
      {"high", 0.005f, 0, 12, true, 80, 1},
      {"medium", 0.01f, 0, 12, true, 70, 2},
      {"low", 0.005f, 4000, 10, true, 60, 4},
      {"minimal", 0.01f, 1500, 10, true, 40, 4},
  };
}

Expected<std::vector<StreamTier>> ParseTiers(std::string_view names) {
  const std::vector<StreamTier> all = DefaultTiers();
  std::vector<StreamTier> out;
  std::size_t from = 0, last = 0;
  bool any = false;
  while (from <= names.size()) {
    const std::size_t comma = std::min(names.find(',', from), names.size());
    const std::string_view name = names.substr(from, comma - from);
    auto it =
        std::find_if(all.begin(), all.end(), [&](const StreamTier& t) { return t.name == name; });
    if (it == all.end()) {
      return Unexpected(ErrorCode::kInvalidArgument,
                        fmt::format("tiers: '{}' is not high, medium, low or minimal", name));
    }
    const std::size_t index = static_cast<std::size_t>(it - all.begin());
    if (any && index <= last) {
      return Unexpected(
          ErrorCode::kInvalidArgument,
          fmt::format("tiers: '{}' is out of order (best first: high, medium, low, minimal)",
                      name));
    }
    out.push_back(*it);
    last = index;
    any = true;
    from = comma + 1;
  }
  return out;
}

TierController::TierController(std::size_t num_tiers, const TierControllerConfig& config)
    : num_tiers_(std::max<std::size_t>(num_tiers, 1)),
      config_(config),
      bytes_(num_tiers_, 0.0),
      ms_(num_tiers_, 0.0),
      observed_(num_tiers_, 0) {}

double TierController::PairMs(std::uint32_t tier) const {
  return ms_[tier] + (tier + 1 < num_tiers_ ? ms_[tier + 1] : 0.0);
}

double TierController::EstimatedKbps(std::uint32_t tier) const {
  double bytes = bytes_[tier];
  if (bytes <= 0) {
    // The next smaller learnt tier, scaled up per rung; unknown all the way down: assume it fits.
    double scale = 1;
    for (std::size_t t = tier + 1; t < num_tiers_; ++t) {
      scale *= 2.5;
      if (bytes_[t] > 0) {
        bytes = bytes_[t] * scale;
        break;
      }
    }
  }
  return bytes * 8.0 * config_.fps / 1000.0;
}

std::vector<std::uint32_t> TierController::Choose(const TierFeedback& feedback) {
  const auto last = static_cast<std::uint32_t>(num_tiers_ - 1);
  // The sender's time for the tiers: the frame period's share, less what the source takes.
  const double budget =
      config_.time_share > 0 && config_.fps > 0
          ? std::max(config_.time_share * 1000.0 / config_.fps - feedback.source_ms, 1e-3)
          : 0.0;
  // The cap: the best tier whose (estimated) bitrate fits in it.
  std::uint32_t cap_tier = 0;
  if (config_.max_kbps > 0) {
    cap_tier = last;
    for (std::uint32_t t = 0; t <= last; ++t) {
      if (EstimatedKbps(t) <= config_.max_kbps) {
        cap_tier = t;
        break;
      }
    }
  }
  peak_uplink_kbps_ = std::max(feedback.uplink_kbps, peak_uplink_kbps_ * 0.999);
  // The uplink: a growing queue steps down at once; a drained queue for a while tries one up.
  if (feedback.queued_bytes > config_.max_queued_bytes) {
    best_ = std::min(last, best_ + 1);
    comfortable_frames_ = 0;
  } else if (feedback.queued_bytes <= config_.max_queued_bytes / 2) {
    // Comfort: the queue holds at most about the frame being sent (on a fast link the last frame
    // is often still in it when the next is chosen, so "empty" would almost never be seen).
    if (++comfortable_frames_ >= config_.up_after_frames && best_ > 0) {
      auto uplink_holds = [&](std::uint32_t t) {
        return feedback.uplink_kbps <= 0 ||
               EstimatedKbps(t) <=
                   config_.headroom * std::max(feedback.uplink_kbps * 2.0, peak_uplink_kbps_);
      };
      auto time_holds = [&](std::uint32_t t) { return budget <= 0 || ms_[t] <= budget; };
      if (uplink_holds(best_ - 1) && time_holds(best_ - 1)) {
        --best_;
      } else if (!time_holds(best_ - 1)) {
        // The ladder is not ordered by time (a decimated 5 mm tier can take longer than a 1 cm
        // one): a better tier past the slow one may fit.
        for (std::uint32_t t = best_ - 1; t-- > 0;) {
          if (time_holds(t) && uplink_holds(t)) {
            best_ = t;
            break;
          }
        }
        // A tier not encoded keeps the time it was learnt at, perhaps in a slow moment: forget a
        // little each quiet while, so that it is tried again.
        for (std::uint32_t t = 0; t < best_; ++t) {
          if (!time_holds(t)) ms_[t] *= 0.8;
        }
      }
      comfortable_frames_ = 0;
    }
  }
  best_ = std::max(best_, cap_tier);
  // The best tier must fit in the budget on its own, the next one joins it when both fit.
  if (budget > 0) {
    while (best_ < last && ms_[best_] > budget) ++best_;
  }
  std::uint32_t first = best_;
  if (feedback.wanted_tier) first = std::max(first, std::min(*feedback.wanted_tier, last));
  std::vector<std::uint32_t> tiers{first};
  // The second tier only when the pair fits the frame's time and, together, the cap: the sender's
  // uplink carries both.
  const bool pair_fits_cap =
      config_.max_kbps <= 0 ||
      EstimatedKbps(first) + EstimatedKbps(first + 1 <= last ? first + 1 : first) <=
          config_.max_kbps;
  if (first < last && (budget <= 0 || PairMs(first) <= budget) && pair_fits_cap) {
    tiers.push_back(first + 1);
  }
  return tiers;
}

void TierController::Observe(std::uint32_t tier, std::size_t bytes, double ms) {
  if (tier >= num_tiers_) return;
  double& b = bytes_[tier];
  b = b <= 0 ? static_cast<double>(bytes) : 0.9 * b + 0.1 * static_cast<double>(bytes);
  // A tier's first frames are slow (its buffers grow, fresh memory is touched): they do not count.
  if (ms > 0 && ++observed_[tier] > kWarmupFrames) {
    double& m = ms_[tier];
    // One slow frame (a page fault storm, a busy neighbour) moves the average by at most 10 %.
    m = m <= 0 ? ms : 0.9 * m + 0.1 * std::min(ms, 2 * m);
  }
}

}  // namespace telemesh::pipeline
