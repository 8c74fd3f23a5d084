#include "telemesh/fleet/uplink.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>

#include <gtest/gtest.h>

#include "telemesh/sim/fleet.hpp"

namespace telemesh::fleet {
namespace {

double Psnr(const ColorImage& a, const ColorImage& b) {
  double se = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Rgb8 p = a.data()[i], q = b.data()[i];
    for (double d : {double(p.r) - q.r, double(p.g) - q.g, double(p.b) - q.b}) se += d * d;
  }
  const double mse = se / (3.0 * static_cast<double>(a.size()));
  return 10.0 * std::log10(255.0 * 255.0 / std::max(mse, 1e-12));
}

// Robot 0's frame 3 of the simulated fleet: scan, three camera images, poses.
RobotFrame SimFrame() {
  sim::FleetConfig c;
  c.robots = 1;
  c.seconds = 1;
  auto fleet = sim::Fleet::Create(c, Parallel(2));
  EXPECT_TRUE(fleet);
  RobotFrame f;
  if (!fleet) return f;
  sim::Fleet& fl = **fleet;
  const Parallel pool(2);
  f.robot = 0;
  f.seq = 3;
  f.t_s = 0.3;
  f.has_geo = true;
  f.geo.lat_deg = 48.1372;
  f.geo.lon_deg = 11.5755;
  f.geo.alt_m = 519.5;
  f.geo.q_enu_base = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()));
  f.T_world_base = fl.PoseAt(0, f.t_s);
  f.velocity_world = {7.9, 0.4, -0.01};
  f.T_base_lidar = fl.T_base_lidar();
  fl.Scan(0, 3, pool, f.scan);
  for (int cam = 0; cam < sim::kFleetCameras; ++cam) {
    RobotImage im;
    im.camera = cam;
    im.model = fl.camera();
    im.T_base_cam = fl.T_base_cam(cam);
    im.t_s = f.t_s + 0.01 * cam;
    fl.RenderCamera(0, cam, im.t_s, pool, im.image);
    f.images.push_back(std::move(im));
  }
  return f;
}

TEST(Uplink, RobotFrameRoundTrips) {
  const RobotFrame f = SimFrame();
  ASSERT_GT(f.scan.cloud.size(), 30000u);
  auto bytes = EncodeUplink(f);
  ASSERT_TRUE(bytes) << bytes.error().ToString();
  auto g = DecodeUplink(*bytes);
  ASSERT_TRUE(g) << g.error().ToString();
  EXPECT_EQ(g->robot, f.robot);
  EXPECT_EQ(g->seq, f.seq);
  EXPECT_EQ(g->t_s, f.t_s);
  EXPECT_TRUE(g->has_geo);
  EXPECT_EQ(g->geo.lat_deg, f.geo.lat_deg);
  EXPECT_EQ(g->geo.q_enu_base.coeffs(), f.geo.q_enu_base.coeffs());
  EXPECT_EQ(g->T_world_base.ToMatrix(), f.T_world_base.ToMatrix());
  EXPECT_EQ(g->T_base_lidar.ToMatrix(), f.T_base_lidar.ToMatrix());
  EXPECT_EQ(g->velocity_world, f.velocity_world);
  EXPECT_EQ(g->scan.cloud.size(), f.scan.cloud.size());
  EXPECT_EQ(g->scan.cloud.labels.size(), f.scan.cloud.size());
  ASSERT_EQ(g->images.size(), 3u);
  std::size_t jpeg_total = 0;
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(g->images[i].camera, f.images[i].camera);
    EXPECT_EQ(g->images[i].t_s, f.images[i].t_s);
    EXPECT_EQ(g->images[i].model.intrinsics.fx, f.images[i].model.intrinsics.fx);
    EXPECT_EQ(g->images[i].T_base_cam.ToMatrix(), f.images[i].T_base_cam.ToMatrix());
    const double psnr = Psnr(f.images[i].image, g->images[i].image);
    EXPECT_GT(psnr, 30.0) << "camera " << i;
    std::printf("camera %zu: PSNR %.1f dB at JPEG quality 80\n", i, psnr);
  }
  auto lidar = EncodeLidarScan(f.scan);
  ASSERT_TRUE(lidar);
  jpeg_total = bytes->size() - lidar->size();
  std::printf("uplink frame: %zu bytes (Lidar %zu, header and three images %zu)\n", bytes->size(),
              lidar->size(), jpeg_total);
  // No geo: the flag is off and the fix is not sent.
  RobotFrame plain = f;
  plain.has_geo = false;
  plain.images.clear();
  auto pb = EncodeUplink(plain);
  ASSERT_TRUE(pb);
  auto pg = DecodeUplink(*pb);
  ASSERT_TRUE(pg);
  EXPECT_FALSE(pg->has_geo);
  EXPECT_TRUE(pg->images.empty());
}

TEST(Uplink, DamagedMessagesNameTheField) {
  RobotFrame f;
  f.robot = 2;
  f.seq = 9;
  f.scan.cloud.positions = {{1, 2, 3}};
  RobotImage im;
  im.model.intrinsics = {8, 4, 10, 10, 4, 2};
  im.image = ColorImage(8, 4, Rgb8{10, 20, 30});
  f.images.push_back(im);
  auto bytes = EncodeUplink(f);
  ASSERT_TRUE(bytes);
  for (std::size_t cut = 0; cut < bytes->size(); cut += 7) {
    auto g = DecodeUplink(std::span(*bytes).first(cut));
    ASSERT_FALSE(g) << cut;
  }
  auto bad = *bytes;
  bad[4] = 7;
  auto g = DecodeUplink(bad);
  ASSERT_FALSE(g);
  EXPECT_NE(g.error().message.find("version 7"), std::string::npos) << g.error().message;
  // T_world_base's first element (byte 4 + 2 + 2 + 4 + 8 + 8 = 28) scaled: not a rotation.
  bad = *bytes;
  const double two = 2.0;
  std::memcpy(bad.data() + 28, &two, 8);
  g = DecodeUplink(bad);
  ASSERT_FALSE(g);
  EXPECT_NE(g.error().message.find("T_world_base"), std::string::npos) << g.error().message;
  // Mismatched image size is refused on encode.
  f.images[0].model.intrinsics.width = 9;
  auto e = EncodeUplink(f);
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("image 0 is 8x4"), std::string::npos) << e.error().message;
}

}  // namespace
}  // namespace telemesh::fleet
