// IMU, GPS and INS attitude of the simulated robots: the true motion plus the error processes of a
// MEMS IMU and a single-frequency GPS receiver (white noise, bias random walks, first-order
// Gauss–Markov drifts). Every draw is a function of the key and the sample index, so runs are
// byte-identical.
#pragma once

#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace telemesh::sim {

struct ImuNoise {
  double rate_hz = 200.0;
  double accel_noise_density =
      2.0e-3;  // white, m/s^2/sqrt(Hz): one sample's sigma is this * sqrt(rate)
  double accel_bias_walk =
      3.0e-4;  // bias random walk, m/s^3/sqrt(Hz): the bias moves this * sqrt(dt) per step
  double accel_bias_initial = 0.03;    // initial bias sigma per axis, m/s^2
  double gyro_noise_density = 1.7e-4;  // rad/s/sqrt(Hz)
  double gyro_bias_walk = 2.0e-5;      // rad/s^2/sqrt(Hz)
  double gyro_bias_initial = 5.0e-4;   // rad/s
};

struct GpsNoise {
  double rate_hz = 5.0;
  double horizontal_sigma_m = 1.0;  // white, per axis (east, north)
  double vertical_sigma_m = 2.0;    // white, up
  double bias_horizontal_m = 1.0;   // Gauss–Markov drift, stationary sigma per horizontal axis...
  double bias_vertical_m = 1.5;     // ...and up
  double bias_tau_s = 60.0;         // its correlation time
};

// INS attitude (the orientation an IMU-GPS unit reports): truth rotated by a small error whose
// roll, pitch and yaw angles are Gauss–Markov processes.
struct InsNoise {
  double roll_pitch_sigma_deg = 0.15;
  double yaw_sigma_deg = 0.4;
  double tau_s = 20.0;
};

struct NavNoise {
  ImuNoise imu;
  GpsNoise gps;
  InsNoise ins;
};

struct ImuSample {
  Eigen::Vector3d accel;            // specific force in base_link, m/s^2 (at rest: +9.81 up)
  Eigen::Vector3d gyro;             // angular rate in base_link, rad/s
  Eigen::Quaterniond q_world_base;  // INS attitude
};

// Sequential error processes of one robot. NextImu and NextGps each advance their own stream by one
// sample.
class NavErrors {
 public:
  NavErrors(const NavNoise& noise, std::uint64_t key);
  void NextImu(const Eigen::Vector3d& accel_true, const Eigen::Vector3d& gyro_true,
               const Eigen::Quaterniond& q_world_base_true, ImuSample& out);
  // East-north-up position, metres.
  Eigen::Vector3d NextGps(const Eigen::Vector3d& p_enu_true);

  // The current error states (for tests).
  const Eigen::Vector3d& accel_bias() const { return accel_bias_; }
  const Eigen::Vector3d& gyro_bias() const { return gyro_bias_; }
  const Eigen::Vector3d& gps_bias() const { return gps_bias_; }
  const Eigen::Vector3d& attitude_error_rad() const { return att_; }

 private:
  double G(std::uint32_t stream, std::uint64_t index, int axis) const;
  NavNoise noise_;
  std::uint64_t key_;
  std::uint64_t imu_n_ = 0, gps_n_ = 0;
  Eigen::Vector3d accel_bias_, gyro_bias_, gps_bias_, att_;
};

// The gravity vector of the local ENU frame, m/s^2.
inline Eigen::Vector3d GravityEnu() { return {0.0, 0.0, -9.80665}; }

// Small-area conversion of ENU metres to WGS84 latitude, longitude (degrees) and height around an
// origin: the tangent plane with the ellipsoid's meridian and prime-vertical radii at the origin
// (under 2 mm off within 300 m).
Eigen::Vector3d EnuToGeodetic(const Eigen::Vector3d& enu,
                              const Eigen::Vector3d& origin_lat_lon_alt);

}  // namespace telemesh::sim
