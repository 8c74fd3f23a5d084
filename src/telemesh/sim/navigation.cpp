#include "telemesh/sim/navigation.hpp"

#include <cmath>
#include <numbers>

#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Vector3d;

constexpr double kRadPerDeg = std::numbers::pi / 180.0;
enum Stream : std::uint32_t {
  kAccelWhite,
  kAccelWalk,
  kGyroWhite,
  kGyroWalk,
  kGpsWhite,
  kGpsBias,
  kAtt,
  kInit
};

}  // namespace

double NavErrors::G(std::uint32_t stream, std::uint64_t index, int axis) const {
  const std::uint64_t h = Mix64(key_ ^ Mix64((static_cast<std::uint64_t>(stream) << 56) ^
                                             (static_cast<std::uint64_t>(axis) << 48) ^ index));
  return static_cast<double>(Gauss(h));
}

NavErrors::NavErrors(const NavNoise& noise, std::uint64_t key) : noise_(noise), key_(key) {
  for (int a = 0; a < 3; ++a) {
    accel_bias_[a] = noise_.imu.accel_bias_initial * G(kInit, 0, a);
    gyro_bias_[a] = noise_.imu.gyro_bias_initial * G(kInit, 1, a);
    // Gauss–Markov states start in their stationary distribution.
    gps_bias_[a] =
        (a < 2 ? noise_.gps.bias_horizontal_m : noise_.gps.bias_vertical_m) * G(kInit, 2, a);
    att_[a] = (a < 2 ? noise_.ins.roll_pitch_sigma_deg : noise_.ins.yaw_sigma_deg) * kRadPerDeg *
              G(kInit, 3, a);
  }
}

void NavErrors::NextImu(const Vector3d& accel_true, const Vector3d& gyro_true,
                        const Eigen::Quaterniond& q_world_base_true, ImuSample& out) {
  const ImuNoise& m = noise_.imu;
  const double dt = 1.0 / m.rate_hz, sq_rate = std::sqrt(m.rate_hz), sq_dt = std::sqrt(dt);
  const std::uint64_t n = imu_n_++;
  // Discrete white noise of a density N sampled at rate f has sigma N * sqrt(f) (IEEE Std 952,
  // Allan variance).
  for (int a = 0; a < 3; ++a) {
    out.accel[a] =
        accel_true[a] + accel_bias_[a] + m.accel_noise_density * sq_rate * G(kAccelWhite, n, a);
    out.gyro[a] =
        gyro_true[a] + gyro_bias_[a] + m.gyro_noise_density * sq_rate * G(kGyroWhite, n, a);
  }
  // Attitude error: first-order Gauss–Markov, x' = phi x + sigma sqrt(1 - phi^2) w.
  const double phi = std::exp(-dt / noise_.ins.tau_s), drive = std::sqrt(1.0 - phi * phi);
  for (int a = 0; a < 3; ++a) {
    const double sigma =
        (a < 2 ? noise_.ins.roll_pitch_sigma_deg : noise_.ins.yaw_sigma_deg) * kRadPerDeg;
    att_[a] = phi * att_[a] + sigma * drive * G(kAtt, n, a);
  }
  const Eigen::Quaterniond err = Eigen::AngleAxisd(att_.z(), Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(att_.y(), Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(att_.x(), Vector3d::UnitX());
  out.q_world_base = (q_world_base_true * err).normalized();
  // Biases walk after the sample (a Wiener process: increments of sigma q sqrt(dt)).
  for (int a = 0; a < 3; ++a) {
    accel_bias_[a] += m.accel_bias_walk * sq_dt * G(kAccelWalk, n, a);
    gyro_bias_[a] += m.gyro_bias_walk * sq_dt * G(kGyroWalk, n, a);
  }
}

Vector3d NavErrors::NextGps(const Vector3d& p_enu_true) {
  const GpsNoise& m = noise_.gps;
  const std::uint64_t n = gps_n_++;
  Vector3d out;
  for (int a = 0; a < 3; ++a) {
    out[a] = p_enu_true[a] + gps_bias_[a] +
             (a < 2 ? m.horizontal_sigma_m : m.vertical_sigma_m) * G(kGpsWhite, n, a);
  }
  const double phi = std::exp(-1.0 / (m.rate_hz * m.bias_tau_s)),
               drive = std::sqrt(1.0 - phi * phi);
  for (int a = 0; a < 3; ++a) {
    gps_bias_[a] = phi * gps_bias_[a] +
                   (a < 2 ? m.bias_horizontal_m : m.bias_vertical_m) * drive * G(kGpsBias, n, a);
  }
  return out;
}

Vector3d EnuToGeodetic(const Vector3d& enu, const Vector3d& origin) {
  constexpr double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
  const double lat = origin.x() * kRadPerDeg, s = std::sin(lat);
  const double w = 1.0 - e2 * s * s;
  const double rn = a / std::sqrt(w);                     // prime vertical
  const double rm = a * (1.0 - e2) / (w * std::sqrt(w));  // meridian
  return {origin.x() + enu.y() / (rm + origin.z()) / kRadPerDeg,
          origin.y() + enu.x() / ((rn + origin.z()) * std::cos(lat)) / kRadPerDeg,
          origin.z() + enu.z()};
}

}  // namespace telemesh::sim
