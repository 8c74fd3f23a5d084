// The fleet's shared vocabulary: what a robot sends once per Lidar revolution, and the grid of map
// nodes the terrain is kept in (docs/fleet.md).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/io/lidar.hpp"

namespace telemesh::fleet {

// A robot's pose as its IMU-GPS reports it: the geodetic fix and the attitude of base_link (x
// forward, y left, z up) in the local east-north-up frame.
struct GeoPose {
  double lat_deg = 0, lon_deg = 0, alt_m = 0;
  Eigen::Quaterniond q_enu_base = Eigen::Quaterniond::Identity();
};

// One camera image of a robot frame with what it takes to project into it.
struct RobotImage {
  int camera = 0;  // 0 front, 1 left, 2 right (the source's numbering)
  CameraModel model;
  Transform3d T_base_cam;  // camera (x right, y down, z forward) to base_link
  double t_s = 0;          // capture time, seconds on the robot's clock
  ColorImage image;        // decoded pixels (the uplink carries JPEG)
};

// What a robot publishes once per Lidar revolution.
struct RobotFrame {
  std::uint32_t robot = 0;  // robot id, unique in a fleet
  std::uint64_t seq = 0;    // revolution index on this robot, from 0, one step per revolution
  double t_s = 0;           // the revolution's start, seconds on the robot's clock
  // Where base_link is: the IMU-GPS solution when the source has one (`has_geo`), and the pose in
  // the map's ENU frame (from the fix and the map's origin, or from a pose file) in any case.
  bool has_geo = false;
  GeoPose geo;
  Transform3d T_world_base;
  // Base_link's velocity in the world frame (m/s), for motion during the sweep; zero if unknown.
  Eigen::Vector3d velocity_world = Eigen::Vector3d::Zero();
  Transform3d T_base_lidar;  // the Lidar's mounting offset
  io::LidarScan scan;        // in the lidar frame; per-point time_s when the source has it
  std::vector<RobotImage> images;
};

// Map nodes tile the ENU x-y plane in squares of `size_m` (default 12.7 m): node (ix, iy) covers
// [ix * size, (ix + 1) * size) x [iy * size, (iy + 1) * size).
inline constexpr double kDefaultNodeSizeM = 12.7;

struct NodeKey {
  std::int32_t ix = 0, iy = 0;
  friend bool operator==(const NodeKey&, const NodeKey&) = default;
  friend auto operator<=>(const NodeKey&, const NodeKey&) = default;
};

NodeKey NodeKeyAt(double x, double y, double size_m);
// The node's minimum corner (x, y) in the world frame.
Eigen::Vector2d NodeOrigin(NodeKey key, double size_m);
Eigen::Vector2d NodeCentre(NodeKey key, double size_m);
// "ix_iy", e.g. "-3_12": the key's name in stores and logs.
std::string NodeName(NodeKey key);

// A scan's identity in the fleet: (robot, seq). Map updates carry it so that a redelivered scan is
// applied once.
struct ScanId {
  std::uint32_t robot = 0;
  std::uint64_t seq = 0;
  friend bool operator==(const ScanId&, const ScanId&) = default;
  friend auto operator<=>(const ScanId&, const ScanId&) = default;
};
std::string ScanName(ScanId id);  // "robot:seq", e.g. "2:1043"

}  // namespace telemesh::fleet
