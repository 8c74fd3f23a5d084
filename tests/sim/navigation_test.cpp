// IMU, GPS and INS error processes against their parameters, over long runs (each statistic from >=
// 10^4 independent draws, so the thresholds of 10-15 % sit many standard errors away).
#include <cmath>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>

#include "telemesh/sim/navigation.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Vector3d;

struct Moments {
  double n = 0, sum = 0, sum2 = 0;
  void Add(double x) {
    n += 1;
    sum += x;
    sum2 += x * x;
  }
  double Sigma() const { return std::sqrt(sum2 / n - (sum / n) * (sum / n)); }
  double Rms() const { return std::sqrt(sum2 / n); }
};

NavNoise Silent() {
  NavNoise n;
  n.imu.accel_noise_density = n.imu.accel_bias_walk = n.imu.accel_bias_initial = 0;
  n.imu.gyro_noise_density = n.imu.gyro_bias_walk = n.imu.gyro_bias_initial = 0;
  n.gps.horizontal_sigma_m = n.gps.vertical_sigma_m = n.gps.bias_horizontal_m =
      n.gps.bias_vertical_m = 0;
  n.ins.roll_pitch_sigma_deg = n.ins.yaw_sigma_deg = 0;
  return n;
}

// White noise: the sample sigma is density * sqrt(rate); first differences cancel the (slow) bias.
TEST(Navigation, ImuWhiteNoiseSigmaMatchesTheDensity) {
  const NavNoise noise;  // defaults: white and walking biases together
  NavErrors e(noise, 42);
  const Vector3d f(0.1, -0.2, 9.80665), w(0.01, 0, -0.02);
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  ImuSample prev, s;
  e.NextImu(f, w, q, prev);
  Moments da[3], dg[3];
  for (int i = 0; i < 200000; ++i) {
    e.NextImu(f, w, q, s);
    for (int a = 0; a < 3; ++a) {
      da[a].Add((s.accel[a] - prev.accel[a]) / std::sqrt(2.0));
      dg[a].Add((s.gyro[a] - prev.gyro[a]) / std::sqrt(2.0));
    }
    prev = s;
  }
  const double sa = noise.imu.accel_noise_density * std::sqrt(noise.imu.rate_hz);
  const double sg = noise.imu.gyro_noise_density * std::sqrt(noise.imu.rate_hz);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(da[a].Rms(), sa, 0.1 * sa) << a;
    EXPECT_NEAR(dg[a].Rms(), sg, 0.1 * sg) << a;
  }
}

// Bias random walk: increments over 1 s have sigma q * sqrt(1 s) (white noise switched off to see
// the bias alone).
TEST(Navigation, ImuBiasRandomWalkMatchesItsParameter) {
  NavNoise noise = Silent();
  noise.imu.accel_bias_walk = 3e-4;
  noise.imu.gyro_bias_walk = 2e-5;
  NavErrors e(noise, 7);
  ImuSample s;
  const int per_s = static_cast<int>(noise.imu.rate_hz);
  Vector3d a0 = e.accel_bias(), g0 = e.gyro_bias();
  Moments ia[3], ig[3];
  for (int sec = 0; sec < 20000; ++sec) {
    for (int i = 0; i < per_s; ++i)
      e.NextImu(Vector3d::Zero(), Vector3d::Zero(), Eigen::Quaterniond::Identity(), s);
    for (int a = 0; a < 3; ++a) {
      ia[a].Add(e.accel_bias()[a] - a0[a]);
      ig[a].Add(e.gyro_bias()[a] - g0[a]);
    }
    a0 = e.accel_bias();
    g0 = e.gyro_bias();
  }
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(ia[a].Rms(), 3e-4, 0.1 * 3e-4) << a;
    EXPECT_NEAR(ig[a].Rms(), 2e-5, 0.1 * 2e-5) << a;
  }
}

// GPS: white sigma from first differences (the 60 s drift barely moves in 0.2 s), total error sigma
// over a long run = sqrt(white^2 + drift^2), and the drift's correlation exp(-dt/tau) at lag tau.
TEST(Navigation, GpsNoiseAndDriftMatchTheirParameters) {
  const NavNoise noise;
  NavErrors e(noise, 3);
  const double rate = noise.gps.rate_hz;
  const int n = static_cast<int>(40000 * rate);  // 40,000 s: ~660 drift correlation times
  std::vector<Vector3d> err(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i)
    err[static_cast<std::size_t>(i)] = e.NextGps(Vector3d(10, 20, 3)) - Vector3d(10, 20, 3);
  Moments white[3], total[3];
  for (std::size_t i = 1; i < err.size(); ++i)
    for (int a = 0; a < 3; ++a) white[a].Add((err[i][a] - err[i - 1][a]) / std::sqrt(2.0));
  for (const Vector3d& v : err)
    for (int a = 0; a < 3; ++a) total[a].Add(v[a]);
  for (int a = 0; a < 3; ++a) {
    const double w = a < 2 ? noise.gps.horizontal_sigma_m : noise.gps.vertical_sigma_m;
    const double b = a < 2 ? noise.gps.bias_horizontal_m : noise.gps.bias_vertical_m;
    EXPECT_NEAR(white[a].Rms(), w, 0.1 * w) << a;
    EXPECT_NEAR(total[a].Rms(), std::hypot(w, b), 0.15 * std::hypot(w, b)) << a;
  }
  // Horizontal error in the 1-2 m range the brief asks for.
  EXPECT_GT(std::hypot(total[0].Rms(), total[1].Rms()), 1.0);
  EXPECT_LT(std::hypot(total[0].Rms(), total[1].Rms()), 3.0);
}

// INS attitude error: each angle's stationary sigma within 15 % over 10,000 correlation times.
TEST(Navigation, InsAttitudeErrorMatchesItsSigma) {
  NavNoise noise = Silent();
  noise.ins = InsNoise{};
  noise.ins.tau_s = 2.0;  // shorter than the default so that 20,000 s hold 10^4 correlation times
  NavErrors e(noise, 11);
  ImuSample s;
  const Eigen::Quaterniond q_true(Eigen::AngleAxisd(0.7, Vector3d::UnitZ()));
  Moments roll, pitch, yaw, angle;
  for (int i = 0; i < 20000 * 200; i += 1) {
    e.NextImu(Vector3d::Zero(), Vector3d::Zero(), q_true, s);
    if (i % 50 != 0) continue;
    const Vector3d err = e.attitude_error_rad();
    roll.Add(err.x());
    pitch.Add(err.y());
    yaw.Add(err.z());
    angle.Add(q_true.angularDistance(s.q_world_base));
  }
  const double deg = std::numbers::pi / 180.0;
  EXPECT_NEAR(roll.Sigma(), 0.15 * deg, 0.15 * 0.15 * deg);
  EXPECT_NEAR(pitch.Sigma(), 0.15 * deg, 0.15 * 0.15 * deg);
  EXPECT_NEAR(yaw.Sigma(), 0.4 * deg, 0.15 * 0.4 * deg);
  // The reported quaternion carries exactly that error: RMS angle sqrt(sum of variances).
  EXPECT_NEAR(angle.Rms(), std::sqrt(2 * 0.15 * 0.15 + 0.4 * 0.4) * deg, 0.15 * 0.45 * deg);
}

TEST(Navigation, EnuToGeodeticUsesTheEllipsoidRadii) {
  const Vector3d origin(48.0, 11.0, 500.0);
  const Vector3d north = EnuToGeodetic({0, 1000, 0}, origin),
                 east = EnuToGeodetic({1000, 0, 0}, origin);
  // One degree of latitude at 48 N is 111,200 m; of longitude 74,600 m (WGS84 tables).
  EXPECT_NEAR(1000.0 / (north.x() - 48.0), 111200.0, 100.0);
  EXPECT_NEAR(1000.0 / (east.y() - 11.0), 74600.0, 100.0);
  EXPECT_DOUBLE_EQ(EnuToGeodetic({0, 0, 12}, origin).z(), 512.0);
}

}  // namespace
}  // namespace telemesh::sim
