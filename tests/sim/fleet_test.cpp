// The terrain scene and the robot fleet: labelled deterministic geometry, smooth trajectories on
// the road, IMU truth consistent with the poses, and byte-identical logs for the same seed.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/trajectory.hpp"
#include "telemesh/sim/fleet.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Vector3d;

TEST(Terrain, SeededSceneHasEveryClassAndALevelRoad) {
  const Parallel pool(2);
  auto a = BuildTerrain({}, pool), b = BuildTerrain({}, pool);
  TerrainConfig other;
  other.seed = 2;
  auto c = BuildTerrain(other, pool);
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->geometry.positions, b->geometry.positions);
  EXPECT_FALSE(a->geometry.positions == c->geometry.positions);
  const SceneGeometry& g = a->geometry;
  ASSERT_EQ(g.labels.size(), g.triangles.size());
  std::map<int, int> count;
  for (const std::uint8_t l : g.labels) ++count[l];
  EXPECT_EQ(count[1], 2 * a->grid_n * a->grid_n);
  EXPECT_GT(count[2], 24 * 10);   // at least two dozen buildings of 10 triangles
  EXPECT_GT(count[3], 100 * 92);  // at least 100 trees (crown 80 + trunk 12)
  EXPECT_GT(count[4], 8 * 20);    // at least 8 cars (two boxes)
  EXPECT_EQ(count[0], 0);
  // The mesh is level across the road: centre and both lane edges at the centre line's height.
  double worst = 0, rise = 0;
  for (int i = 0; i < 400; ++i) {
    const double u = 2 * M_PI * i / 400;
    const Vector3d c0 = a->RoadCentre(u);
    const Vector3d d = a->RoadCentre(u + 1e-5) - a->RoadCentre(u - 1e-5);
    const Eigen::Vector2d left = Eigen::Vector2d(-d.y(), d.x()).normalized();
    for (const double lateral : {-3.5, 0.0, 3.5}) {
      const double z = a->GroundHeight(c0.x() + lateral * left.x(), c0.y() + lateral * left.y());
      worst = std::max(worst, std::abs(z - c0.z()));
    }
    rise = std::max(rise, std::abs(c0.z() - a->RoadCentre(0).z()));
  }
  EXPECT_LT(worst, 0.05);
  EXPECT_GT(rise, 1.0);  // the road does go over hills
  EXPECT_GT(a->road_length_m, 450.0);
  TerrainConfig bad;
  bad.cell_m = 0;
  auto e = BuildTerrain(bad, pool);
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("cell_m"), std::string::npos);
}

TEST(Fleet, RobotsDriveSmoothlyInTheirLaneFromDistinctStarts) {
  FleetConfig c;
  c.robots = 3;
  auto f = Fleet::Create(c, Parallel(2));
  ASSERT_TRUE(f) << f.error().ToString();
  const Fleet& fleet = **f;
  for (int r = 0; r < 3; ++r) {
    for (int q = r + 1; q < 3; ++q)
      EXPECT_GT((fleet.PoseAt(r, 0).t - fleet.PoseAt(q, 0).t).norm(), 50.0);
    double prev_speed = -1;
    for (int i = 0; i < 600; ++i) {
      const double t = i * 0.1;
      const Transform3d T = fleet.PoseAt(r, t), T1 = fleet.PoseAt(r, t + 0.1);
      const double speed = (T1.t - T.t).norm() / 0.1;
      // +-15 % around the mean on the centre line; the lane 1.75 m off it adds +-3 % in the bends.
      EXPECT_GT(speed, 0.8 * c.speed_mps);
      EXPECT_LT(speed, 1.2 * c.speed_mps);
      if (prev_speed > 0) {
        EXPECT_LT(std::abs(speed - prev_speed), 0.3);  // < 3 m/s^2 along the path
      }
      prev_speed = speed;
      const double lateral = fleet.terrain().RoadDistance(T.t.x(), T.t.y());
      EXPECT_NEAR(lateral, -1.75, 0.3) << r << " " << t;
      EXPECT_NEAR(T.t.z(), fleet.terrain().GroundHeight(T.t.x(), T.t.y()), 0.02);
    }
  }
}

// The IMU truth integrates back to the poses: gyro over 0.1 s gives the rotation, and the specific
// force plus gravity gives the second difference of position.
TEST(Fleet, ImuTruthIsConsistentWithThePoses) {
  FleetConfig c;
  c.robots = 1;
  auto f = Fleet::Create(c, Parallel(1));
  ASSERT_TRUE(f);
  const Fleet& fleet = **f;
  for (double t = 1.0; t < 60.0; t += 3.7) {
    Eigen::Matrix3d R = fleet.PoseAt(0, t).R;
    const double dt = 0.005;
    for (int k = 0; k < 20; ++k) {
      Vector3d a, w;
      fleet.ImuTruth(0, t + (k + 0.5) * dt, a, w);
      R = R * Eigen::AngleAxisd(w.norm() * dt,
                                w.norm() > 0 ? Vector3d(w.normalized()) : Vector3d::UnitZ());
    }
    const Eigen::AngleAxisd err(R.transpose() * fleet.PoseAt(0, t + 0.1).R);
    EXPECT_LT(err.angle(), 1e-4) << t;
    Vector3d a, w;
    fleet.ImuTruth(0, t, a, w);
    const double h = 0.05;
    const Vector3d acc =
        (fleet.PoseAt(0, t + h).t - 2 * fleet.PoseAt(0, t).t + fleet.PoseAt(0, t - h).t) / (h * h);
    EXPECT_LT((fleet.PoseAt(0, t).R * a + GravityEnu() - acc).norm(), 0.01) << t;
    EXPECT_NEAR(a.z(), 9.8, 2.0);  // mostly gravity: hills add at most ~1.5 m/s^2 at 8 m/s
  }
}

// The front camera sees the road below the horizon (dark asphalt ahead of the robot) and sky above
// it; the side cameras see the terrain's ground and sky too.
TEST(Fleet, CamerasSeeRoadGroundAndSky) {
  FleetConfig c;
  c.robots = 1;
  const Parallel pool(2);
  auto f = Fleet::Create(c, pool);
  ASSERT_TRUE(f);
  ColorImage img;
  (*f)->RenderCamera(0, 0, 2.0, pool, img);
  ASSERT_EQ(img.width(), 640);
  ASSERT_EQ(img.height(), 480);
  const auto at = [&](int x, int y) {
    return img.data()[static_cast<std::ptrdiff_t>(y) * 640 + x];
  };
  // Road straight ahead at the bottom: grey (r = g = b within a few levels) and dark.
  int road = 0, sky = 0;
  for (int x = 280; x < 360; ++x) {
    const Rgb8 p = at(x, 470);
    if (std::abs(p.r - p.b) < 12 && p.r < 90) ++road;
    const Rgb8 q = at(x, 5);
    if (q.b > q.r + 10 && q.b > 180) ++sky;
  }
  EXPECT_GT(road, 70);
  EXPECT_GT(sky, 70);
  for (int cam = 1; cam < kFleetCameras; ++cam) {
    (*f)->RenderCamera(0, cam, 2.0, pool, img);
    int green_or_grey = 0;
    for (int x = 0; x < 640; x += 8) {
      const Rgb8 p = at(x, 475);
      if (p.b < 170)
        ++green_or_grey;  // grass, gravel or asphalt: darker than the sky's blue (>= 210)
    }
    EXPECT_GT(green_or_grey, 70) << cam;
  }
}

std::map<std::string, std::string> ReadTree(const std::filesystem::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    files[std::filesystem::relative(e.path(), dir).string()] =
        std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  return files;
}

Status WriteLogs(const std::filesystem::path& dir, int threads, std::uint64_t seed) {
  FleetConfig c;
  c.robots = 2;
  c.seconds = 0.2;
  c.seed = seed;
  const Parallel pool(threads);
  TELEMESH_ASSIGN_OR_RETURN(auto fleet, Fleet::Create(c, pool));
  TELEMESH_ASSIGN_OR_RETURN(auto w, FleetWriter::Create(dir, *fleet));
  for (std::int64_t k = 0; k < w.steps(); ++k) TELEMESH_RETURN_IF_ERROR(w.WriteStep(k, pool));
  return w.Close();
}

TEST(Fleet, SameSeedGivesByteIdenticalLogsThatReadBack) {
  testing::ScratchDir a, b, c;
  ASSERT_TRUE(WriteLogs(a.path(), 1, 5));
  ASSERT_TRUE(WriteLogs(b.path(), 2, 5));
  ASSERT_TRUE(WriteLogs(c.path(), 2, 6));
  const auto fa = ReadTree(a.path()), fb = ReadTree(b.path()), fc = ReadTree(c.path());
  ASSERT_EQ(fa.size(), fb.size());
  for (const auto& [name, bytes] : fa) {
    ASSERT_TRUE(fb.count(name)) << name;
    EXPECT_TRUE(bytes == fb.at(name)) << name << " differs between two runs with seed 5";
  }
  EXPECT_NE(fa.at("robot_0/lidar/000000.pcd"), fc.at("robot_0/lidar/000000.pcd"));
  // 2 revolutions, 2 x 3 camera images, 40 IMU and 1 GPS sample per robot; files read back.
  for (const char* f :
       {"fleet.json", "gt/terrain.ply", "robot_1/lidar/000001.pcd", "robot_1/cam2/000001.jpg",
        "robot_0/imu.csv", "robot_0/gps.csv", "robot_0/frames.csv", "robot_0/groundtruth.txt"}) {
    EXPECT_TRUE(fa.count(f)) << f;
  }
  auto pcd = io::ReadPcd(a.path() / "robot_0/lidar/000001.pcd");
  ASSERT_TRUE(pcd) << pcd.error().ToString();
  EXPECT_GT(pcd->cloud.size(), 30000u);
  EXPECT_EQ(pcd->cloud.labels.size(), pcd->cloud.size());
  EXPECT_EQ(pcd->fields, (std::vector<std::string>{"x", "y", "z", "intensity", "ring", "azimuth",
                                                   "t", "label"}));
  auto ply = io::ReadPly(a.path() / "gt/terrain.ply");
  ASSERT_TRUE(ply) << ply.error().ToString();
  EXPECT_GT(ply->mesh.num_triangles(), 80000u);
  EXPECT_EQ(ply->labels.size(), ply->mesh.num_vertices());
  auto gt = io::ReadTumTrajectory(a.path() / "robot_0/groundtruth.txt");
  ASSERT_TRUE(gt) << gt.error().ToString();
  EXPECT_EQ(gt->size(), 40u);
  std::ifstream imu(a.path() / "robot_0/imu.csv");
  int lines = 0;
  for (std::string line; std::getline(imu, line);) ++lines;
  EXPECT_EQ(lines, 41);
}

}  // namespace
}  // namespace telemesh::sim
