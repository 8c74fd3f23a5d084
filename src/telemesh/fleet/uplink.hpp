// The robot uplink message (docs/fleet.md, "Uplink"): one fleet::RobotFrame as bytes. A versioned
// header with the robot, sequence, time and poses; the Lidar scan through the Lidar codec
// (lidar_codec.hpp); each camera image as JPEG with its camera model and mounting.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/fleet/lidar_codec.hpp"
#include "telemesh/fleet/types.hpp"

namespace telemesh::fleet {

inline constexpr std::uint16_t kUplinkVersion = 1;
inline constexpr int kUplinkMaxImages = 16;

struct UplinkConfig {
  int jpeg_quality = 80;  // 1-100
  LidarCodecConfig lidar;
};

// kInvalidArgument for more than kUplinkMaxImages images, an image whose size differs from its
// camera model's, or a setting out of range (the message names it).
Expected<std::vector<std::uint8_t>> EncodeUplink(const RobotFrame& frame,
                                                 const UplinkConfig& config = {});

// Safe on untrusted bytes: every size, count, pose and camera model is checked (kCorrupt or
// kUnsupported naming the field and value). Images come back as decoded JPEG pixels.
Expected<RobotFrame> DecodeUplink(std::span<const std::uint8_t> bytes);

}  // namespace telemesh::fleet
