// Robot sources: live simulated robots against sim::Fleet, pacing, fleet logs read back, KITTI
// folders with poses, and the errors.
#include "telemesh/fleet/robot_source.hpp"

#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/trajectory.hpp"
#include "telemesh/sim/fleet.hpp"

namespace telemesh::fleet {
namespace {

using Eigen::Vector3d;

RobotSourceOptions Fast() {
  RobotSourceOptions o;
  o.pace = 0;
  return o;
}

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180.0 / M_PI;
}

TEST(RobotSource, LiveSimMatchesTheFleet) {
  const Parallel pool(2);
  auto src = OpenRobotSource("sim://fleet?robots=2&robot=1&seconds=3&seed=4", Fast(), pool);
  ASSERT_TRUE(src) << src.error().ToString();
  EXPECT_EQ((*src)->robot(), 1u);
  EXPECT_EQ((*src)->rate_hz(), 10.0);
  sim::FleetConfig c;
  c.robots = 2;
  c.seconds = 3;
  c.seed = 4;
  auto fleet = sim::Fleet::Create(c, pool);
  ASSERT_TRUE(fleet);
  sim::Fleet& f = **fleet;
  RobotFrame frame;
  io::LidarScan scan;
  ColorImage image;
  for (std::int64_t n = 0; n < 12; ++n) {
    auto more = (*src)->Next(frame);
    ASSERT_TRUE(more && *more) << n;
    EXPECT_EQ(frame.robot, 1u);
    EXPECT_EQ(frame.seq, static_cast<std::uint64_t>(n));
    EXPECT_DOUBLE_EQ(frame.t_s, 0.1 * static_cast<double>(n));
    if (n < 3 || n == 11) {
      f.Scan(1, n, pool, scan);
      ASSERT_EQ(frame.scan.cloud.positions, scan.cloud.positions) << n;
      EXPECT_EQ(frame.scan.time_s, scan.time_s);
      EXPECT_EQ(frame.scan.ring, scan.ring);
      ASSERT_EQ(frame.images.size(), 3u);
      for (const RobotImage& im : frame.images) {
        f.RenderCamera(1, im.camera, im.t_s, pool, image);
        EXPECT_EQ(im.t_s, frame.t_s);
        ASSERT_EQ(im.image.size(), image.size());
        EXPECT_TRUE(
            std::equal(image.data(), image.data() + image.size(), im.image.data(),
                       [](Rgb8 a, Rgb8 b) { return a.r == b.r && a.g == b.g && a.b == b.b; }))
            << "camera " << im.camera;
      }
    }
    // The IMU-GPS solution: within the GPS noise (white 1 m + drift 1 m horizontal, 2 + 1.5 m up;
    // 4 sigma) and the INS error (0.15 / 0.4 degrees) of the truth, never the truth itself.
    const Transform3d truth = f.PoseAt(1, frame.t_s);
    const Vector3d e = frame.T_world_base.t - truth.t;
    EXPECT_LT(e.head<2>().norm(), 4.0 * std::sqrt(2.0) * std::sqrt(2.0)) << n;
    EXPECT_LT(std::abs(e.z()), 4.0 * 2.5) << n;
    EXPECT_GT(e.norm(), 1e-3) << n;
    EXPECT_LT(AngleDeg(frame.T_world_base.R, truth.R), 2.0) << n;
    EXPECT_GT(AngleDeg(frame.T_world_base.R, truth.R), 1e-4) << n;
    ASSERT_TRUE(frame.has_geo);
    const Vector3d geo = sim::EnuToGeodetic(frame.T_world_base.t, c.origin_lat_lon_alt);
    EXPECT_NEAR(frame.geo.lat_deg, geo.x(), 1e-9);
    EXPECT_NEAR(frame.geo.lon_deg, geo.y(), 1e-9);
    EXPECT_NEAR(frame.geo.alt_m, geo.z(), 1e-6);
    EXPECT_EQ(frame.T_base_lidar.t, f.T_base_lidar().t);
    if (n >= 10) {
      // A full two-second baseline of fixes: about 0.7 m/s of noise per axis.
      const Vector3d v_true =
          (f.PoseAt(1, frame.t_s + 0.01).t - f.PoseAt(1, frame.t_s - 0.01).t) / 0.02;
      EXPECT_LT((frame.velocity_world - v_true).head<2>().norm(), 3.0) << n;
    }
  }
}

// Return times of every frame, seconds after opening.
void Drain(const std::string& uri, const Parallel& pool, std::vector<double>& t) {
  auto src = OpenRobotSource(uri, RobotSourceOptions(), pool);
  ASSERT_TRUE(src) << src.error().ToString();
  RobotFrame frame;
  t.clear();
  const auto start = std::chrono::steady_clock::now();
  while (true) {
    auto more = (*src)->Next(frame);
    ASSERT_TRUE(more) << more.error().ToString();
    if (!*more) break;
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
}

Status WriteLog(const std::filesystem::path& dir, const sim::FleetConfig& c, const Parallel& pool) {
  TELEMESH_ASSIGN_OR_RETURN(auto fleet, sim::Fleet::Create(c, pool));
  TELEMESH_ASSIGN_OR_RETURN(auto w, sim::FleetWriter::Create(dir, *fleet));
  for (std::int64_t k = 0; k < w.steps(); ++k) TELEMESH_RETURN_IF_ERROR(w.WriteStep(k, pool));
  return w.Close();
}

TEST(RobotSource, PacingHoldsTheRateAndPaceZeroRunsFast) {
  const Parallel pool(2);
  testing::ScratchDir dir;
  sim::FleetConfig c;
  c.robots = 1;
  c.seconds = 0.8;
  c.camera_hz = 0;
  ASSERT_TRUE(WriteLog(dir.path(), c, pool));
  std::vector<double> sim_paced, sim_fast, log_paced, log_fast;
  Drain("sim://terrain?robot=2&seconds=0.8&camera_hz=0", pool, sim_paced);
  Drain("sim://terrain?robot=2&seconds=0.8&camera_hz=0&pace=0", pool, sim_fast);
  Drain(dir.path().string() + "?robot=0", pool, log_paced);
  Drain(dir.path().string() + "?robot=0&pace=0", pool, log_fast);
  for (const auto* t : {&sim_paced, &sim_fast, &log_paced, &log_fast}) ASSERT_EQ(t->size(), 8u);
  for (const auto* t : {&sim_paced, &log_paced}) {
    for (std::size_t n = 1; n < t->size(); ++n) {
      // Never sooner than 0.1 s after the frame before, nor than 0.1 n s after frame 0 (steady
      // clock; sleeping never wakes early).
      EXPECT_GE((*t)[n] - (*t)[n - 1], 0.1 - 1e-4) << n;
      EXPECT_GE((*t)[n] - (*t)[0], 0.1 * static_cast<double>(n) - 1e-4) << n;
    }
  }
  const auto span = [](const std::vector<double>& t) { return t.back() - t.front(); };
  // Reading a 1.6 MB revolution takes milliseconds: unpaced, the log runs far faster than 10 Hz.
  EXPECT_LT(span(log_fast), 0.5 * span(log_paced));
  // The simulator costs tens of milliseconds per revolution on two threads, so unpaced it is at
  // least not slower than paced (on a loaded machine it may be about as slow).
  EXPECT_LE(span(sim_fast), 1.1 * span(sim_paced));
  std::printf("7 intervals: sim paced %.3f s, pace=0 %.3f s; log paced %.3f s, pace=0 %.3f s\n",
              span(sim_paced), span(sim_fast), span(log_paced), span(log_fast));
}

TEST(RobotSource, FleetLogReadsBackToTheSamePointsAndPoses) {
  const Parallel pool(2);
  testing::ScratchDir dir;
  sim::FleetConfig c;
  c.robots = 1;
  c.seconds = 1.2;
  c.camera_hz = 5;
  c.seed = 9;
  ASSERT_TRUE(WriteLog(dir.path(), c, pool));
  auto live = OpenRobotSource("sim://terrain?robots=1&robot=0&seconds=1.2&camera_hz=5&seed=9",
                              Fast(), pool);
  auto log = OpenRobotSource((dir.path() / "robot_0").string(), Fast(), pool);
  auto log2 = OpenRobotSource(dir.path().string() + "?robot=0&frames=3&pace=0", {}, pool);
  ASSERT_TRUE(live) << live.error().ToString();
  ASSERT_TRUE(log) << log.error().ToString();
  ASSERT_TRUE(log2) << log2.error().ToString();
  RobotFrame a, b, d;
  int frames = 0, images = 0;
  while (true) {
    auto more_a = (*live)->Next(a);
    auto more_b = (*log)->Next(b);
    ASSERT_TRUE(more_a && more_b) << (more_b ? "" : more_b.error().ToString());
    ASSERT_EQ(*more_a, *more_b);
    if (!*more_a) break;
    ++frames;
    EXPECT_EQ(b.seq, a.seq);
    EXPECT_NEAR(b.t_s, a.t_s, 1e-9);
    ASSERT_EQ(b.scan.cloud.positions, a.scan.cloud.positions) << b.seq;
    EXPECT_EQ(b.scan.cloud.labels, a.scan.cloud.labels);
    EXPECT_EQ(b.scan.ring, a.scan.ring);
    EXPECT_EQ(b.scan.azimuth_deg, a.scan.azimuth_deg);
    EXPECT_EQ(b.scan.time_s, a.scan.time_s);
    EXPECT_EQ(b.scan.intensity, a.scan.intensity);
    // The CSVs keep 0.1 mm of the fixes and 1e-9 of the quaternions.
    EXPECT_LT((b.T_world_base.t - a.T_world_base.t).norm(), 2e-4) << b.seq;
    EXPECT_LT(AngleDeg(b.T_world_base.R, a.T_world_base.R), 1e-5) << b.seq;
    EXPECT_NEAR(b.geo.lat_deg, a.geo.lat_deg, 1e-8);
    EXPECT_NEAR(b.geo.lon_deg, a.geo.lon_deg, 1e-8);
    EXPECT_LT((b.velocity_world - a.velocity_world).norm(), 1e-3);
    EXPECT_TRUE(b.has_geo);
    EXPECT_LT((b.T_base_lidar.t - a.T_base_lidar.t).norm(), 1e-12);
    ASSERT_EQ(b.images.size(), a.images.size()) << b.seq;
    for (std::size_t i = 0; i < b.images.size(); ++i) {
      ++images;
      const RobotImage &x = a.images[i], &y = b.images[i];
      EXPECT_EQ(y.camera, x.camera);
      EXPECT_NEAR(y.t_s, x.t_s, 1e-9);
      EXPECT_EQ(y.model.intrinsics.width, x.model.intrinsics.width);
      EXPECT_NEAR(y.model.intrinsics.fx, x.model.intrinsics.fx, 1e-9);
      EXPECT_LT((y.T_base_cam.t - x.T_base_cam.t).norm(), 1e-9);
      ASSERT_EQ(y.image.size(), x.image.size());
      // JPEG at quality 90 of a noisy image: a few grey levels off on average.
      double err = 0;
      for (std::size_t p = 0; p < x.image.size(); ++p)
        err += std::abs(int(x.image.data()[p].g) - int(y.image.data()[p].g));
      EXPECT_LT(err / double(x.image.size()), 4.0) << "camera " << x.camera;
    }
  }
  EXPECT_EQ(frames, 12);
  EXPECT_EQ(images, 6 * 3);  // 5 Hz: every other revolution
  int n2 = 0;
  while (true) {
    auto more = (*log2)->Next(d);
    ASSERT_TRUE(more) << more.error().ToString();
    if (!*more) break;
    ++n2;
  }
  EXPECT_EQ(n2, 3);
}

TEST(RobotSource, KittiFolderWithPoses) {
  TELEMESH_REQUIRE_DATA(data, "kitti_velodyne_6frames_patchworkpp");
  const Parallel pool(1);
  auto refused = OpenRobotSource(data.string(), Fast(), pool);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("poses=FILE"), std::string::npos)
      << refused.error().message;
  RobotSourceOptions o = Fast();
  o.poses = (data / "poses_velo_estimated_icp.txt").string();
  auto src = OpenRobotSource(data.string(), o, pool);
  ASSERT_TRUE(src) << src.error().ToString();
  auto text = io::ReadFileText(o.poses);
  ASSERT_TRUE(text);
  auto expected = io::ParseKittiPoses(*text, o.poses);
  ASSERT_TRUE(expected && expected->size() >= 6u);
  RobotFrame frame;
  int n = 0;
  std::vector<Transform3d> poses;
  while (true) {
    auto more = (*src)->Next(frame);
    ASSERT_TRUE(more) << more.error().ToString();
    if (!*more) break;
    EXPECT_EQ(frame.seq, static_cast<std::uint64_t>(n));
    EXPECT_FALSE(frame.has_geo);
    EXPECT_GT(frame.scan.cloud.size(), 120000u);
    EXPECT_EQ(frame.scan.intensity.size(), frame.scan.cloud.size());
    EXPECT_TRUE(frame.images.empty());
    poses.push_back(frame.T_world_base);
    EXPECT_EQ(frame.T_world_base.t, (*expected)[static_cast<std::size_t>(n)].t);
    EXPECT_EQ(frame.T_world_base.R, (*expected)[static_cast<std::size_t>(n)].R);
    ++n;
  }
  EXPECT_EQ(n, 6);
  // The car drives forward about 0.7 m per scan (SOURCE.md).
  for (std::size_t i = 1; i < poses.size(); ++i) {
    const double step = (poses[i].t - poses[i - 1].t).norm();
    EXPECT_GT(step, 0.6) << i;
    EXPECT_LT(step, 0.8) << i;
  }
  EXPECT_EQ(poses[0].t, Vector3d::Zero());
  // The same poses given in the URI.
  auto uri =
      OpenRobotSource(data.string() + "?poses=poses_velo_estimated_icp.txt&pace=0", {}, pool);
  ASSERT_TRUE(uri) << uri.error().ToString();
}

TEST(RobotSource, KittiFolderWithTumPosesCalibAndImages) {
  TELEMESH_REQUIRE_DATA(data, "kitti_velodyne_6frames_patchworkpp");
  testing::ScratchDir dir;
  std::filesystem::create_directories(dir.path() / "velodyne");
  std::filesystem::create_directories(dir.path() / "image_02");
  for (const char* n : {"000000", "000001"}) {
    std::filesystem::copy_file(data / "velodyne" / (std::string(n) + ".bin"),
                               dir.path() / "velodyne" / (std::string(n) + ".bin"));
  }
  // One image only (scan 1 has none), 40 x 30 pixels.
  ColorImage img(40, 30, Rgb8{10, 20, 30});
  img.data()[5] = {200, 100, 50};
  auto png = io::EncodePng(img.view());
  ASSERT_TRUE(png);
  ASSERT_TRUE(io::WriteFileAtomic(dir.path() / "image_02" / "000000.png", *png));
  ASSERT_TRUE(io::WriteFileAtomic(dir.path() / "times.txt", "0.5\n0.6\n"));
  // TUM poses bracketing the scan times: x moves 1 m per 0.2 s.
  ASSERT_TRUE(io::WriteFileAtomic(dir.path() / "traj.txt",
                                  "0.4 0 0 0 0 0 0 1\n0.6 1 0 0 0 0 0 1\n0.8 2 0 0 0 0 0 1\n"));
  // KITTI odometry calib: P2 with fx 700, cx 20, and a 0.06 m baseline term; Tr a rotation of
  // Velodyne axes (x forward) to camera axes (z forward) with an offset.
  ASSERT_TRUE(io::WriteFileAtomic(dir.path() / "calib.txt",
                                  "P0: 700 0 20 0 0 700 15 0 0 0 1 0\n"
                                  "P2: 700 0 20 42 0 700 15 0 0 0 1 0\n"
                                  "Tr: 0 -1 0 0.1 0 0 -1 -0.2 1 0 0 -0.3\n"));
  const Parallel pool(1);
  RobotSourceOptions o = Fast();
  o.poses = "traj.txt";
  o.calib = "calib.txt";
  auto src = OpenRobotSource(dir.path().string(), o, pool);
  ASSERT_TRUE(src) << src.error().ToString();
  RobotFrame f;
  auto more = (*src)->Next(f);
  ASSERT_TRUE(more && *more);
  EXPECT_DOUBLE_EQ(f.t_s, 0.5);
  EXPECT_NEAR(f.T_world_base.t.x(), 0.5, 1e-9);  // interpolated between 0.4 and 0.6
  ASSERT_EQ(f.images.size(), 1u);
  const RobotImage& im = f.images[0];
  EXPECT_EQ(im.camera, 2);
  EXPECT_EQ(im.image.width(), 40);
  EXPECT_EQ(im.model.intrinsics.height, 30);
  EXPECT_EQ(im.model.intrinsics.fx, 700.0);
  EXPECT_EQ(im.model.intrinsics.cx, 20.0);
  EXPECT_EQ(im.image.data()[5].r, 200);
  // A Velodyne point maps into camera 2 as P2 * Tr * p (homogeneous).
  const Vector3d p_velo(10, 2, 1);
  Eigen::Matrix<double, 3, 4> P2, Tr;
  P2 << 700, 0, 20, 42, 0, 700, 15, 0, 0, 0, 1, 0;
  Tr << 0, -1, 0, 0.1, 0, 0, -1, -0.2, 1, 0, 0, -0.3;
  const Vector3d p_cam0 = Tr.leftCols<3>() * p_velo + Tr.col(3);
  const Vector3d uvw = P2.leftCols<3>() * p_cam0 + P2.col(3);
  const Vector3d p_cam2 = im.T_base_cam.Inverse() * p_velo;
  EXPECT_NEAR(p_cam2.x() / p_cam2.z() * 700 + 20, uvw.x() / uvw.z(), 1e-9);
  EXPECT_NEAR(p_cam2.y() / p_cam2.z() * 700 + 15, uvw.y() / uvw.z(), 1e-9);
  more = (*src)->Next(f);
  ASSERT_TRUE(more && *more);
  EXPECT_NEAR(f.T_world_base.t.x(), 1.0, 1e-9);
  EXPECT_NEAR(f.velocity_world.x(), 5.0, 1e-6);
  EXPECT_TRUE(f.images.empty());
  more = (*src)->Next(f);
  ASSERT_TRUE(more && !*more);
  // A pose file of another shape is refused by name.
  ASSERT_TRUE(io::WriteFileAtomic(dir.path() / "bad.txt", "1 2 3\n"));
  o.poses = "bad.txt";
  auto bad = OpenRobotSource(dir.path().string(), o, pool);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("bad.txt"), std::string::npos) << bad.error().message;
}

TEST(RobotSource, ErrorsNameTheKeyValueOrFile) {
  const Parallel pool(1);
  const auto message = [&](const std::string& uri) {
    auto s = OpenRobotSource(uri, Fast(), pool);
    return s ? std::string("opened") : s.error().message;
  };
  EXPECT_NE(message("sim://fleet?robots=2&robot=5").find("robot=5"), std::string::npos);
  EXPECT_NE(message("sim://terrain?colour=1").find("'colour'"), std::string::npos);
  EXPECT_NE(message("sim://terrain?seconds=x").find("seconds=x"), std::string::npos);
  EXPECT_NE(message("sim://room").find("sim://terrain"), std::string::npos);
  EXPECT_NE(message("/nonexistent/fleet").find("/nonexistent/fleet"), std::string::npos);
  testing::ScratchDir dir;
  EXPECT_NE(message(dir.path().string()).find("fleet.json"), std::string::npos);
}

}  // namespace
}  // namespace telemesh::fleet
