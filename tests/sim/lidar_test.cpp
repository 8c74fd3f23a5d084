// The HDL-32E simulation: beam table and point count, range noise against its specification, exact
// noise-free points on the mesh, and labels that agree with the geometry they hit.
#include <cmath>
#include <numbers>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "telemesh/core/bvh.hpp"
#include "telemesh/sim/fleet.hpp"
#include "telemesh/sim/lidar.hpp"
#include "telemesh/sim/terrain.hpp"

namespace telemesh::sim {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

LidarModel Hdl32() {
  auto m = LidarModelByName("hdl-32e");
  EXPECT_TRUE(m);
  return *m;
}

TEST(Lidar, UnknownModelIsAnErrorNamingTheChoices) {
  auto m = LidarModelByName("vlp-64");
  ASSERT_FALSE(m);
  EXPECT_NE(m.error().message.find("hdl-32e"), std::string::npos);
  EXPECT_NE(m.error().message.find("vlp-64"), std::string::npos);
}

// Inside a closed 40 m box every ray returns: 2170 azimuth steps x 32 beams, each ring at its table
// elevation.
TEST(Lidar, BeamElevationsAndPointsPerRevolution) {
  const LidarModel m = Hdl32();
  ASSERT_EQ(m.elevation_deg.size(), 32u);
  EXPECT_NEAR(m.elevation_deg.front(), -30.67, 1e-4);
  EXPECT_NEAR(m.elevation_deg.back(), 10.67, 1e-4);
  for (std::size_t r = 1; r < 32; ++r)
    EXPECT_NEAR(m.elevation_deg[r] - m.elevation_deg[r - 1], 1.3335, 5e-4);
  SceneGeometry box;
  Aabb b;
  b.Extend(Eigen::Vector3f(-20, -20, -5));
  b.Extend(Eigen::Vector3f(20, 20, 15));
  box.AddBox(b, Material::kWall, true, 1);
  TriangleBvh bvh;
  bvh.Build(box.positions, box.triangles);
  const std::vector<Transform3d> poses(static_cast<std::size_t>(m.azimuth_steps),
                                       Transform3d::Identity());
  io::LidarScan scan;
  CastRevolution(m, box, bvh, poses, {false, false}, 1, Parallel(2), scan);
  ASSERT_EQ(scan.cloud.size(), 2170u * 32u);
  std::vector<double> max_err(32, 0.0);
  std::set<float> azimuths;
  for (std::size_t i = 0; i < scan.cloud.size(); ++i) {
    const Eigen::Vector3f& p = scan.cloud.positions[i];
    const double el = std::atan2(p.z(), std::hypot(p.x(), p.y())) * kRadToDeg;
    const std::size_t ring = scan.ring[i];
    max_err[ring] = std::max(max_err[ring], std::abs(el - m.elevation_deg[ring]));
    double az = std::atan2(p.y(), p.x()) * kRadToDeg;
    if (az < 0) az += 360.0;
    EXPECT_NEAR(std::remainder(az - scan.azimuth_deg[i], 360.0), 0.0, 1e-3) << i;
    azimuths.insert(scan.azimuth_deg[i]);
    EXPECT_GE(scan.time_s[i], 0.0f);
    EXPECT_LT(scan.time_s[i], 0.1f);
  }
  EXPECT_EQ(azimuths.size(), 2170u);
  for (std::size_t r = 0; r < 32; ++r) EXPECT_LT(max_err[r], 1e-3) << "ring " << r;
}

// Range noise on flat ground at known range (the sensor 1.9 m above an infinite-looking plane):
// sigma within 10 %.
TEST(Lidar, RangeNoiseMatchesItsSigmaOnFlatGround) {
  const LidarModel m = Hdl32();
  SceneGeometry ground;
  ground.AddTiledQuad({-150, -150, 0}, {150, -150, 0}, {150, 150, 0}, {-150, 150, 0},
                      Material::kWall, 10.0f);
  TriangleBvh bvh;
  bvh.Build(ground.positions, ground.triangles);
  const std::vector<Transform3d> poses(
      static_cast<std::size_t>(m.azimuth_steps),
      Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 1.9)));
  io::LidarScan scan;
  CastRevolution(m, ground, bvh, poses, {true, false}, 7, Parallel(2), scan);
  ASSERT_GT(scan.cloud.size(), 40000u);
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < scan.cloud.size(); ++i) {
    const double el = m.elevation_deg[scan.ring[i]] / kRadToDeg;
    ASSERT_LT(el, 0.0);
    const double expected = 1.9 / -std::sin(el);
    const double err = scan.cloud.positions[i].cast<double>().norm() - expected;
    sum += err;
    sum2 += err * err;
  }
  const double n = static_cast<double>(scan.cloud.size());
  const double mean = sum / n, sigma = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(sigma, m.range_sigma_m, 0.1 * m.range_sigma_m);
  EXPECT_LT(std::abs(mean), 0.001);
}

class FleetLidar : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    FleetConfig c;
    c.robots = 2;
    c.seconds = 1;
    c.lidar_noise = {false, false};
    auto f = Fleet::Create(c, Parallel(2));
    ASSERT_TRUE(f) << f.error().ToString();
    fleet_ = f->release();
  }
  static void TearDownTestSuite() {
    delete fleet_;
    fleet_ = nullptr;
  }
  static Fleet* fleet_;
};
Fleet* FleetLidar::fleet_ = nullptr;

// Noise-free points, moved to the world with the pose of their own firing time, lie on the scene
// mesh within 1 mm; the hit triangle's label agrees with the closest triangle's, and ground points
// sit on the heightfield.
TEST_F(FleetLidar, NoiseFreePointsLieOnTheMeshAndLabelsAgreeWithGeometry) {
  ASSERT_NE(fleet_, nullptr);
  const Parallel pool(2);
  io::LidarScan scan;
  LidarTruth truth;
  fleet_->Scan(1, 3, pool, scan, &truth);
  ASSERT_GT(scan.cloud.size(), 30000u);
  const TerrainScene& terrain = fleet_->terrain();
  TriangleMesh mesh;
  mesh.positions = terrain.geometry.positions;
  mesh.triangles = terrain.geometry.triangles;
  const TriangleBvh closest(mesh);
  const double t0 = 3 / fleet_->lidar().rate_hz;
  double worst = 0;
  int label_mismatch = 0, checked = 0;
  std::vector<int> per_class(5, 0);
  for (std::size_t i = 0; i < scan.cloud.size(); i += 7) {
    const Transform3d T = fleet_->PoseAt(1, t0 + scan.time_s[i]) * fleet_->T_base_lidar();
    const Eigen::Vector3d p = T * scan.cloud.positions[i].cast<double>();
    const ClosestPoint c = closest.Closest(p.cast<float>());
    worst = std::max(worst, static_cast<double>(c.distance));
    const std::uint8_t label = scan.cloud.labels[i];
    ASSERT_GE(label, 1);
    ASSERT_LE(label, 4);
    ++per_class[label];
    ++checked;
    if (terrain.geometry.labels[c.triangle] != label) ++label_mismatch;
    EXPECT_EQ(terrain.geometry.labels[truth.triangle[i]], label);
    if (label == static_cast<std::uint8_t>(TerrainClass::kGround)) {
      EXPECT_NEAR(p.z(), terrain.GroundHeight(p.x(), p.y()), 1e-3) << i;
    } else {
      EXPECT_GT(p.z(), terrain.GroundHeight(p.x(), p.y()) - 0.6)
          << i;  // objects stand on the ground
    }
  }
  EXPECT_LT(worst, 1e-3);
  // Corners where two classes meet can have an equally close triangle of the other class.
  EXPECT_LT(label_mismatch, checked / 200 + 1);
  EXPECT_GT(per_class[1], 1000);
  EXPECT_GT(per_class[2] + per_class[3] + per_class[4], 50);
}

// Motion during the sweep: the robot moves ~0.8 m in a revolution. The same sweep cast from the
// start pose alone and read back with the per-point time (as a consumer deskews) lands far off the
// mesh: the per-step poses matter, and the on-mesh test above would catch their loss.
TEST_F(FleetLidar, SweepIsCastFromThePoseOfEachFiringTime) {
  ASSERT_NE(fleet_, nullptr);
  const Parallel pool(2);
  const double t0 = 0.5;
  const double moved = (fleet_->PoseAt(0, t0).t - fleet_->PoseAt(0, t0 + 0.1).t).norm();
  EXPECT_GT(moved, 0.5);
  EXPECT_LT(moved, 1.2);
  const std::vector<Transform3d> frozen(static_cast<std::size_t>(fleet_->lidar().azimuth_steps),
                                        fleet_->PoseAt(0, t0) * fleet_->T_base_lidar());
  io::LidarScan scan;
  CastRevolution(fleet_->lidar(), fleet_->terrain().geometry, fleet_->bvh(), frozen, {false, false},
                 1, pool, scan);
  TriangleMesh mesh;
  mesh.positions = fleet_->terrain().geometry.positions;
  mesh.triangles = fleet_->terrain().geometry.triangles;
  const TriangleBvh closest(mesh);
  double late_worst = 0;
  for (std::size_t i = 0; i < scan.cloud.size(); i += 5) {
    if (scan.time_s[i] < 0.09f) continue;
    const Transform3d T = fleet_->PoseAt(0, t0 + scan.time_s[i]) * fleet_->T_base_lidar();
    const Eigen::Vector3d p = T * scan.cloud.positions[i].cast<double>();
    late_worst =
        std::max(late_worst, static_cast<double>(closest.Closest(p.cast<float>()).distance));
  }
  EXPECT_GT(late_worst, 0.1);
}

// Dropouts: on a bright plane only the random 1 % is lost; on a dark (glass-like) one the grazing
// beam fades out.
TEST(Lidar, DropoutsFollowReflectanceAndTheRandomRate) {
  const LidarModel m = Hdl32();
  const std::vector<Transform3d> poses(
      static_cast<std::size_t>(m.azimuth_steps),
      Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 1.9)));
  for (const Material material : {Material::kWall, Material::kGlass}) {
    SceneGeometry ground;
    ground.AddTiledQuad({-150, -150, 0}, {150, -150, 0}, {150, 150, 0}, {-150, 150, 0}, material,
                        10.0f);
    TriangleBvh bvh;
    bvh.Build(ground.positions, ground.triangles);
    io::LidarScan clean, noisy;
    CastRevolution(m, ground, bvh, poses, {false, false}, 3, Parallel(2), clean);
    CastRevolution(m, ground, bvh, poses, {false, true}, 3, Parallel(2), noisy);
    ASSERT_EQ(clean.cloud.size(), 2170u * 23u);  // rings 0-22 look down; ring 23 is level
    std::vector<int> per_ring(32, 0);
    for (const std::uint8_t r : noisy.ring) ++per_ring[r];
    if (material == Material::kWall) {
      const double lost =
          1.0 - static_cast<double>(noisy.cloud.size()) / static_cast<double>(clean.cloud.size());
      EXPECT_NEAR(lost, m.dropout, 0.2 * m.dropout);
      EXPECT_GT(per_ring[22], 2000);
    } else {
      EXPECT_EQ(per_ring[22], 0);     // -1.33 deg: 82 m at grazing incidence on a dark surface
      EXPECT_GT(per_ring[21], 2000);  // -2.67 deg: 41 m, still returns
    }
  }
}

}  // namespace
}  // namespace telemesh::sim
