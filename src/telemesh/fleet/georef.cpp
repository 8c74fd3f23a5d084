#include "telemesh/fleet/georef.hpp"

#include <cmath>
#include <numbers>

namespace telemesh::fleet {
namespace {

using Eigen::Vector3d;

constexpr double kRadPerDeg = std::numbers::pi / 180.0;

// WGS84 meridian and prime-vertical radii at a latitude (the model of sim::EnuToGeodetic).
void Radii(double lat_rad, double& rm, double& rn) {
  constexpr double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
  const double s = std::sin(lat_rad);
  const double w = 1.0 - e2 * s * s;
  rn = a / std::sqrt(w);
  rm = a * (1.0 - e2) / (w * std::sqrt(w));
}

}  // namespace

Vector3d GeodeticToEnu(const Vector3d& lla, const Vector3d& origin) {
  const double lat = origin.x() * kRadPerDeg;
  double rm = 0, rn = 0;
  Radii(lat, rm, rn);
  return {(lla.y() - origin.y()) * kRadPerDeg * (rn + origin.z()) * std::cos(lat),
          (lla.x() - origin.x()) * kRadPerDeg * (rm + origin.z()), lla.z() - origin.z()};
}

Transform3d WorldFromGeoPose(const GeoPose& pose, const Vector3d& origin) {
  return Transform3d::FromQuaternion(
      pose.q_enu_base, GeodeticToEnu({pose.lat_deg, pose.lon_deg, pose.alt_m}, origin));
}

// Seed 003 eq. (1).
Vector3d SeedGlobalPoint(const Eigen::Matrix3d& R_j, const Vector3d& P_C, const Vector3d& L_0,
                         const Vector3d& L_j, const Vector3d& L_i) {
  return R_j * (P_C + L_0) + L_j - L_i;
}

Transform3d InterpolatePose(const Transform3d& a, const Transform3d& b, double s) {
  const Eigen::Quaterniond qa(a.R), qb(b.R);
  return Transform3d::FromQuaternion(qa.slerp(s, qb), a.t + s * (b.t - a.t));
}

void ScanToWorld(const io::LidarScan& scan, const Transform3d& T_base_lidar,
                 const Transform3d& T_world_base0, const Transform3d& T_world_base1, double dt_s,
                 std::vector<Eigen::Vector3f>& out) {
  const std::vector<Eigen::Vector3f>& p = scan.cloud.positions;
  out.resize(p.size());
  if (scan.time_s.size() != p.size() || dt_s <= 0) {
    ScanToWorldOnePose(scan, T_base_lidar, T_world_base0, out);
    return;
  }
  // The rotation from the start pose to the end pose as an axis and angle, so each point's
  // attitude is R0 * exp(s * angle * axis) (slerp) without a quaternion per point.
  const Eigen::AngleAxisd step(T_world_base0.R.transpose() * T_world_base1.R);
  const Vector3d axis = step.axis(), dt = T_world_base1.t - T_world_base0.t;
  const double angle = step.angle();
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double s = static_cast<double>(scan.time_s[i]) / dt_s;
    const Vector3d p_base = T_base_lidar * p[i].cast<double>();
    const Vector3d r = Eigen::AngleAxisd(s * angle, axis) * p_base;
    out[i] = (T_world_base0.R * r + T_world_base0.t + s * dt).cast<float>();
  }
}

void FrameToWorld(const RobotFrame& frame, double revolution_s, std::vector<Eigen::Vector3f>& out) {
  Transform3d T1 = frame.T_world_base;
  T1.t += frame.velocity_world * revolution_s;
  ScanToWorld(frame.scan, frame.T_base_lidar, frame.T_world_base, T1, revolution_s, out);
}

void ScanToWorldOnePose(const io::LidarScan& scan, const Transform3d& T_base_lidar,
                        const Transform3d& T_world_base, std::vector<Eigen::Vector3f>& out) {
  const std::vector<Eigen::Vector3f>& p = scan.cloud.positions;
  out.resize(p.size());
  // Eq. (1) with the Lidar's mounting rotation applied first (identity on the paper's robot).
  const Vector3d L_0 = T_base_lidar.t, L_j = T_world_base.t, L_i = Vector3d::Zero();
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vector3d P_C = T_base_lidar.R * p[i].cast<double>();
    out[i] = SeedGlobalPoint(T_world_base.R, P_C, L_0, L_j, L_i).cast<float>();
  }
}

}  // namespace telemesh::fleet
