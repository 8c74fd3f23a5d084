// The hand-held scan's IMU: exact derivatives of the trajectory (the gyro integrates back to the
// poses, the specific force is the position's second derivative less gravity), the samples of each
// frame set, and the fleet's error model on top.
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "telemesh/sim/room_scan.hpp"

namespace telemesh::sim {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

Eigen::Matrix3d ExpSo3(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

RoomScanConfig ImuConfig(bool floor, bool noise) {
  RoomScanConfig c;
  c.imu = true;
  c.noise = noise;
  c.floor = floor;
  return c;
}

// All samples of frame sets 0..frames-1, in order.
std::vector<telemesh::ImuSample> Collect(RoomScan& scan, int frames) {
  std::vector<telemesh::ImuSample> all, set;
  for (int i = 0; i < frames; ++i) {
    EXPECT_TRUE(scan.ImuSince(i, set));
    all.insert(all.end(), set.begin(), set.end());
  }
  return all;
}

// Integrates the noiseless gyro (linear between samples, midpoint exponential steps) over each
// frame interval and compares with the poses' relative rotation. Returns the worst error in deg.
double WorstGyroErrorDeg(bool floor, double t_start, int frames) {
  const Parallel pool(1);
  auto scan = RoomScan::Create(ImuConfig(floor, false), pool);
  EXPECT_TRUE(scan) << scan.error().ToString();
  RoomScan& s = **scan;
  const double fps = s.config().fps;
  const int first = static_cast<int>(std::lround(t_start * fps));
  std::vector<telemesh::ImuSample> imu, set;
  for (int i = first; i <= first + frames + 1; ++i) {
    EXPECT_TRUE(s.ImuSince(i, set));
    imu.insert(imu.end(), set.begin(), set.end());
  }
  const auto gyro_at = [&](double t) {  // linear interpolation of the samples
    std::size_t k = 1;
    while (k + 1 < imu.size() && static_cast<double>(imu[k].t_ns) * 1e-9 < t) ++k;
    const double ta = static_cast<double>(imu[k - 1].t_ns) * 1e-9,
                 tb = static_cast<double>(imu[k].t_ns) * 1e-9;
    const double u = (t - ta) / (tb - ta);
    return Eigen::Vector3d((1 - u) * imu[k - 1].gyro + u * imu[k].gyro);
  };
  double worst = 0;
  for (int i = first + 1; i <= first + frames; ++i) {
    const double t0 = (i - 1) / fps, t1 = i / fps;
    std::vector<double> knots = {t0};
    for (const telemesh::ImuSample& m : imu) {
      const double t = static_cast<double>(m.t_ns) * 1e-9;
      if (t > t0 && t < t1) knots.push_back(t);
    }
    knots.push_back(t1);
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    for (std::size_t k = 0; k + 1 < knots.size(); ++k) {
      const double dt = knots[k + 1] - knots[k];
      R = R * ExpSo3(gyro_at(knots[k] + 0.5 * dt) * dt);
    }
    const Eigen::Matrix3d truth = s.PoseAt(t0).R.transpose() * s.PoseAt(t1).R;
    const double err = Eigen::AngleAxisd(R.transpose() * truth).angle() * kRadToDeg;
    worst = std::max(worst, err);
  }
  return worst;
}

TEST(ScanImu, NoiselessGyroIntegratesToTheRelativeRotationOfEachFrame) {
  // Room: the loop with tremor; floor: walking and turning a full circle.
  const double room = WorstGyroErrorDeg(false, 3.0, 60);
  const double floor = WorstGyroErrorDeg(true, 20.0, 60);
  EXPECT_LT(room, 0.01);
  EXPECT_LT(floor, 0.01);
  std::printf("worst gyro integration error per frame: room %.2e deg, floor %.2e deg\n", room,
              floor);
}

TEST(ScanImu, SpecificForceIsTheSecondDerivativeLessGravityAndReadsGravityOnAverage) {
  const Parallel pool(1);
  for (const bool floor : {false, true}) {
    for (const bool tremor : {true, false}) {
      RoomScanConfig c = ImuConfig(floor, false);
      if (!tremor) c.tremor_m = c.tremor_deg = 0.0;
      auto scan = RoomScan::Create(c, pool);
      ASSERT_TRUE(scan);
      const RoomScan& s = **scan;
      double worst = 0, mean_norm = 0;
      Eigen::Vector3d mean_world = Eigen::Vector3d::Zero();
      int n = 0;
      for (double t = 1.0; t < 41.0; t += 0.0137) {
        Eigen::Vector3d f, w;
        s.ImuTruth(t, f, w);
        const double h = 1e-3;
        const Eigen::Vector3d acc =
            (s.PoseAt(t + h).t - 2.0 * s.PoseAt(t).t + s.PoseAt(t - h).t) / (h * h);
        const Eigen::Vector3d f_world = s.PoseAt(t).R * f;
        worst = std::max(worst, (f_world + Eigen::Vector3d(0, 0, -9.80665) - acc).norm());
        mean_norm += f.norm();
        mean_world += f_world;
        ++n;
      }
      mean_norm /= n;
      mean_world /= n;
      const std::string what =
          std::string(floor ? "floor" : "room") + (tremor ? "" : ", no tremor");
      EXPECT_LT(worst, 0.01) << what;
      // Averaged in the world, the specific force is gravity's reaction, +9.81 up. Without tremor
      // the walk is gentle and every reading is about g; the tremor's 3 mm at up to 5.3 Hz adds
      // accelerations of a few m/s^2 (its readings average about 10.3 in magnitude).
      EXPECT_LT((mean_world - Eigen::Vector3d(0, 0, 9.80665)).norm(), 0.05) << what;
      if (!tremor) {
        EXPECT_NEAR(mean_norm, 9.80665, 0.05) << what;
      }
      std::printf("%s: mean |f| %.3f m/s^2, world mean (%.3f %.3f %.3f)\n", what.c_str(), mean_norm,
                  mean_world.x(), mean_world.y(), mean_world.z());
    }
  }
}

TEST(ScanImu, FrameSetsHoldTheSamplesSinceThePreviousSetWithTheFleetsNoise) {
  const Parallel pool(1);
  auto clean = RoomScan::Create(ImuConfig(false, false), pool);
  auto noisy = RoomScan::Create(ImuConfig(false, true), pool);
  ASSERT_TRUE(clean && noisy);
  const int frames = 301;  // sets 0..300 cover t in [0, 10 s]
  const std::vector<telemesh::ImuSample> a = Collect(**clean, frames), b = Collect(**noisy, frames);
  ASSERT_EQ(a.size(), 2001u);  // 200 Hz: samples 0..2000
  ASSERT_EQ(b.size(), a.size());
  for (std::size_t k = 0; k < a.size(); ++k)
    ASSERT_EQ(a[k].t_ns, static_cast<std::int64_t>(k) * 5'000'000);
  // The white noise's sigma from first differences of the error (the bias hardly moves in 5 ms).
  const ImuNoise model;
  double sa = 0, sg = 0;
  for (std::size_t k = 1; k < a.size(); ++k) {
    const Eigen::Vector3d da = (b[k].accel - a[k].accel) - (b[k - 1].accel - a[k - 1].accel);
    const Eigen::Vector3d dg = (b[k].gyro - a[k].gyro) - (b[k - 1].gyro - a[k - 1].gyro);
    sa += da.squaredNorm();
    sg += dg.squaredNorm();
  }
  const double m = 3.0 * 2.0 * static_cast<double>(a.size() - 1);
  const double accel_sigma = std::sqrt(sa / m), gyro_sigma = std::sqrt(sg / m);
  EXPECT_NEAR(accel_sigma, model.accel_noise_density * std::sqrt(model.rate_hz),
              0.1 * model.accel_noise_density * std::sqrt(model.rate_hz));
  EXPECT_NEAR(gyro_sigma, model.gyro_noise_density * std::sqrt(model.rate_hz),
              0.1 * model.gyro_noise_density * std::sqrt(model.rate_hz));
  // Deterministic, also when a set is asked for again (the error processes restart).
  std::vector<telemesh::ImuSample> again;
  ASSERT_TRUE((*noisy)->ImuSince(150, again));
  ASSERT_FALSE(again.empty());
  const auto first = static_cast<std::size_t>(again.front().t_ns / 5'000'000);
  EXPECT_EQ(again.front().accel, b[first].accel);
  EXPECT_EQ(again.back().gyro, b[first + again.size() - 1].gyro);
}

}  // namespace
}  // namespace telemesh::sim
