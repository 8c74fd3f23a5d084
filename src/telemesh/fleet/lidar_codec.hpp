// Lidar scan codec for the robot uplink (docs/fleet.md, "Uplink"): the points of one revolution as
// a quantized range image (ring x azimuth bin), each range predicted from its left neighbour in the
// ring and the ring below (LOCO-I's median edge detector), residuals zig-zag + varint + zstd;
// intensity, per-point time and labels in their own zstd'd channels.
//
// Accuracy: a point in the image comes back at its range rounded to `range_step_m` (within half a
// step along the ray), in its own direction within half of `angle_step_deg` in azimuth and in
// elevation (stored as residuals from the bin's azimuth and the ring's elevation, zero for an
// ideal spinning Lidar). Points that do not fit (no ring, a second return in an occupied bin, a
// range beyond 2^31 steps, non-finite values) are kept exactly in an exception list, never
// dropped. Decoded image points carry their bin's azimuth in `azimuth_deg`. Times come back within
// half of `time_step_s`; intensity and labels exactly (intensity as u8 when every value is an
// integer 0-255, float32 otherwise).
//
// Order: decoded points come bin by bin (ascending azimuth), ring by ring within a bin, then the
// exceptions in their original order. Thread-safety: the functions are reentrant.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/io/lidar.hpp"

namespace telemesh::fleet {

struct LidarCodecConfig {
  double range_step_m = 0.002;  // the HDL-32E's own range resolution: lossless for its packets
  int azimuth_bins = 2170;      // per revolution (HDL-32E firing cycles at 10 Hz); 1-65535
  // Each image point's direction is kept as residuals from its bin's azimuth and its ring's
  // elevation, quantized to this step (1e-6 to 0.065 degree).
  double angle_step_deg = 0.001;
  double time_step_s = 1e-7;  // per-point time quantum
  int zstd_level = 3;
};

struct LidarCodecStats {
  std::size_t image_points = 0;
  std::size_t exceptions = 0;
  std::size_t bytes = 0;
};

// kInvalidArgument when an attribute is neither empty nor one per point, or a setting is out of
// range (the message names it).
Expected<std::vector<std::uint8_t>> EncodeLidarScan(const io::LidarScan& scan,
                                                    const LidarCodecConfig& config = {},
                                                    LidarCodecStats* stats = nullptr);

// Safe on untrusted bytes: every size and count is checked before it is used (kCorrupt naming the
// field and value); at most 2^24 points are accepted.
Expected<io::LidarScan> DecodeLidarScan(std::span<const std::uint8_t> bytes);

}  // namespace telemesh::fleet
