// Global coordinates for the fleet: geodetic fixes to the map's local east-north-up frame, the
// robot's pose from its IMU-GPS, and Lidar points to the world (seed 003 eq. 1, and the per-point
// form that follows the robot through the sweep).
#pragma once

#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "telemesh/core/transform.hpp"
#include "telemesh/fleet/types.hpp"
#include "telemesh/io/lidar.hpp"

namespace telemesh::fleet {

// WGS84 latitude, longitude (degrees) and height (metres) to ENU metres around the map origin
// (lat, lon, alt): the tangent plane with the ellipsoid's meridian and prime-vertical radii at the
// origin, the exact inverse of sim::EnuToGeodetic (under 2 mm off the ellipsoid within 300 m).
Eigen::Vector3d GeodeticToEnu(const Eigen::Vector3d& lat_lon_alt,
                              const Eigen::Vector3d& origin_lat_lon_alt);

// T_world_base of a robot from its IMU-GPS solution: the fix in the map's ENU frame, the attitude
// as reported (q_enu_base). The fix is taken as base_link's origin (the GPS antenna offset is part
// of the source's calibration).
Transform3d WorldFromGeoPose(const GeoPose& pose, const Eigen::Vector3d& origin_lat_lon_alt);

// Seed 003 eq. (1), as written: P_G = R_j (P_C + L_0) + L_j - L_i, where
//   P_C  a point in the Lidar frame (the paper's Lidar axes are those of the GPS/IMU: no rotation),
//   L_0  the sensor offset: the Lidar's position in base_link (T_base_lidar.t),
//   R_j  the robot's attitude at time j (T_world_base.R),
//   L_j  base_link's position at time j and L_i the map origin, both in one Cartesian frame (e.g.
//        ENU of the robot's start); L_j - L_i is base_link's position in the map.
// One pose per revolution: every point of a sweep gets the same R_j and L_j.
Eigen::Vector3d SeedGlobalPoint(const Eigen::Matrix3d& R_j, const Eigen::Vector3d& P_C,
                                const Eigen::Vector3d& L_0, const Eigen::Vector3d& L_j,
                                const Eigen::Vector3d& L_i);

// The pose a fraction s (0..1) of the way from a to b: translation linear, rotation by slerp.
Transform3d InterpolatePose(const Transform3d& a, const Transform3d& b, double s);

// The form we use: every point moved by base_link's pose at its own firing time. The scan is in
// the Lidar frame of each point's firing time (scan.time_s, seconds from the revolution's start);
// the pose at time t is InterpolatePose(T_world_base0, T_world_base1, t / dt_s), where
// T_world_base0 is the pose at the revolution's start and T_world_base1 the pose dt_s later (the
// next frame's). A scan without time_s uses T_world_base0 for every point. `out` keeps its
// allocation; one point per scan point.
void ScanToWorld(const io::LidarScan& scan, const Transform3d& T_base_lidar,
                 const Transform3d& T_world_base0, const Transform3d& T_world_base1, double dt_s,
                 std::vector<Eigen::Vector3f>& out);

// ScanToWorld for a robot frame: the second pose is T_world_base moved by velocity_world over one
// revolution (`revolution_s`, 0.1 s at 10 Hz), the attitude held (a frame carries no angular rate).
void FrameToWorld(const RobotFrame& frame, double revolution_s, std::vector<Eigen::Vector3f>& out);

// Seed 003 eq. (1) for a whole scan with one pose (T_world_base) for every point.
void ScanToWorldOnePose(const io::LidarScan& scan, const Transform3d& T_base_lidar,
                        const Transform3d& T_world_base, std::vector<Eigen::Vector3f>& out);

}  // namespace telemesh::fleet
