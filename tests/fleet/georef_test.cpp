#include "telemesh/fleet/georef.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "telemesh/core/parallel.hpp"
#include "telemesh/sim/fleet.hpp"
#include "telemesh/sim/navigation.hpp"

namespace telemesh::fleet {
namespace {

using Eigen::Vector3d;

TEST(Georef, GeodeticRoundTripsWithTheSimulatorWithinAMillimetre) {
  const Vector3d origin(48.1372, 11.5755, 519.0);
  double worst = 0;
  for (double e = -1000; e <= 1000; e += 250) {
    for (double n = -1000; n <= 1000; n += 250) {
      const Vector3d enu(e, n, 0.37 * e / 100.0);
      const Vector3d back = GeodeticToEnu(sim::EnuToGeodetic(enu, origin), origin);
      worst = std::max(worst, (back - enu).norm());
    }
  }
  EXPECT_LT(worst, 1e-3);
  // One degree of latitude is about 111.2 km at 48 degrees north.
  const Vector3d north = GeodeticToEnu({49.1372, 11.5755, 519.0}, origin);
  EXPECT_NEAR(north.y(), 111.2e3, 0.2e3);
  EXPECT_NEAR(north.x(), 0.0, 1e-9);
}

TEST(Georef, GeoPoseGivesTheWorldPose) {
  const Vector3d origin(48.0, 11.0, 500.0);
  const Vector3d enu(12.0, -30.0, 2.5);
  GeoPose g;
  const Vector3d lla = sim::EnuToGeodetic(enu, origin);
  g.lat_deg = lla.x();
  g.lon_deg = lla.y();
  g.alt_m = lla.z();
  g.q_enu_base = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Vector3d::UnitZ()));
  const Transform3d T = WorldFromGeoPose(g, origin);
  EXPECT_LT((T.t - enu).norm(), 1e-6);
  EXPECT_LT((T.R - g.q_enu_base.toRotationMatrix()).norm(), 1e-12);
}

TEST(Georef, SeedEquationOneIsRotationThenOffsets) {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.5 * M_PI, Vector3d::UnitZ()).toRotationMatrix();
  const Vector3d p = SeedGlobalPoint(R, {1, 0, 0}, {0, 0, 2}, {10, 20, 3}, {4, 5, 1});
  EXPECT_LT((p - Vector3d(6, 16, 4)).norm(), 1e-12);
}

// Points of a simulated revolution (noise off) land on the terrain's mesh when each point gets the
// pose at its own firing time; one pose per revolution leaves them measurably off.
TEST(Georef, SweepPointsLandOnTheTerrain) {
  Parallel pool(2);
  sim::FleetConfig cfg;
  cfg.robots = 1;
  cfg.lidar_noise.range = false;
  cfg.lidar_noise.dropouts = false;
  auto fleet = sim::Fleet::Create(cfg, pool);
  ASSERT_TRUE(fleet) << fleet.error().message;
  sim::Fleet& f = **fleet;
  const double dt = 1.0 / f.lidar().rate_hz;
  io::LidarScan scan;
  std::vector<Eigen::Vector3f> moved, still;
  std::vector<float> d_moved, d_still;
  for (const std::int64_t index : {3, 41}) {
    f.Scan(0, index, pool, scan);
    ASSERT_EQ(scan.time_s.size(), scan.cloud.size());
    const double t0 = static_cast<double>(index) * dt;
    ScanToWorld(scan, f.T_base_lidar(), f.PoseAt(0, t0), f.PoseAt(0, t0 + dt), dt, moved);
    ScanToWorldOnePose(scan, f.T_base_lidar(), f.PoseAt(0, t0), still);
    for (std::size_t i = 0; i < moved.size(); i += 7) {
      d_moved.push_back(f.bvh().Closest(moved[i]).distance);
      d_still.push_back(f.bvh().Closest(still[i]).distance);
    }
  }
  auto quantile = [](std::vector<float> v, double q) {
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
  };
  const float moved_max = quantile(d_moved, 1.0), still_p90 = quantile(d_still, 0.9);
  std::printf("per-point poses: max %.4f m, p90 %.4f m; one pose: p90 %.3f m, median %.3f m\n",
              moved_max, quantile(d_moved, 0.9), still_p90, quantile(d_still, 0.5));
  EXPECT_LT(moved_max, 0.03f);
  EXPECT_GT(still_p90, 0.05f);
  EXPECT_GT(still_p90, 20.0f * quantile(d_moved, 0.9));
}

TEST(Georef, FrameToWorldUsesTheVelocity) {
  RobotFrame frame;
  frame.T_base_lidar = Transform3d::FromRt(Eigen::Matrix3d::Identity(), {0, 0, 2});
  frame.velocity_world = {8, 0, 0};
  frame.scan.cloud.positions = {{1, 0, 0}, {1, 0, 0}};
  frame.scan.time_s = {0.0f, 0.05f};
  std::vector<Eigen::Vector3f> out;
  FrameToWorld(frame, 0.1, out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_LT((out[0] - Eigen::Vector3f(1, 0, 2)).norm(), 1e-6f);
  EXPECT_LT((out[1] - Eigen::Vector3f(1.4f, 0, 2)).norm(), 1e-6f);
}

}  // namespace
}  // namespace telemesh::fleet
