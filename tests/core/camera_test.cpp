#include "telemesh/core/camera.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace telemesh {
namespace {

// Kinect v2 depth camera as libfreenect2 reports a typical unit.
CameraModel KinectV2Depth() {
  CameraModel cam;
  cam.intrinsics = {512, 424, 365.456, 365.456, 254.878, 205.395};
  cam.distortion.k1 = 0.0905474;
  cam.distortion.k2 = -0.26819;
  cam.distortion.k3 = 0.0950862;
  return cam;
}

// A wide lens with tangential and rational terms, the hardest model we accept.
CameraModel WideRational() {
  CameraModel cam;
  cam.intrinsics = {1280, 720, 610.0, 612.0, 639.2, 361.7};
  cam.distortion = {0.45, -0.03, 0.0008, -0.0005, -0.005, 0.78, 0.05, -0.02};
  return cam;
}

double MaxRoundTripErrorPx(const CameraModel& cam, double depth) {
  double worst = 0;
  const PinholeIntrinsics& k = cam.intrinsics;
  for (double v = 0; v < k.height; v += 7.3) {
    for (double u = 0; u < k.width; u += 7.3) {
      const Eigen::Vector3d p = cam.Unproject({u, v}, depth);
      EXPECT_NEAR(p.z(), depth, 1e-12);
      const Eigen::Vector2d back = cam.Project(p);
      worst = std::max(worst, (back - Eigen::Vector2d(u, v)).norm());
    }
  }
  return worst;
}

TEST(Camera, ProjectUnprojectRoundTripPinhole) {
  CameraModel cam;
  cam.intrinsics = PinholeIntrinsics::FromFov(640, 480, 62.0, 48.6);
  for (double z : {0.3, 1.0, 4.5, 60.0})
    EXPECT_LT(MaxRoundTripErrorPx(cam, z), 1e-6) << "depth " << z;
}

TEST(Camera, ProjectUnprojectRoundTripWithDistortion) {
  for (const CameraModel& cam : {KinectV2Depth(), WideRational()}) {
    for (double z : {0.5, 2.0, 4.5}) EXPECT_LT(MaxRoundTripErrorPx(cam, z), 1e-6) << "depth " << z;
  }
}

// Distort(Undistort(x)) == x within 1e-4 px at every pixel of the image.
TEST(Camera, UndistortInvertsDistortOverTheWholeImage) {
  for (const CameraModel& cam : {KinectV2Depth(), WideRational()}) {
    const PinholeIntrinsics& k = cam.intrinsics;
    double worst = 0;
    for (int v = 0; v < k.height; ++v) {
      for (int u = 0; u < k.width; ++u) {
        const Eigen::Vector2d xd((u - k.cx) / k.fx, (v - k.cy) / k.fy);
        const Eigen::Vector2d xu = cam.Undistort(xd);
        const Eigen::Vector2d again = cam.Distort(xu);
        worst =
            std::max(worst, std::hypot((again.x() - xd.x()) * k.fx, (again.y() - xd.y()) * k.fy));
      }
    }
    EXPECT_LT(worst, 1e-4);
  }
}

TEST(Camera, DistortionMovesCornersAsTheCoefficientsSay) {
  const CameraModel cam = KinectV2Depth();
  // On the optical axis distortion is the identity; off it, radial factor 1 + k1 r^2 + k2 r^4 + k3
  // r^6.
  EXPECT_NEAR((cam.Distort({0, 0})).norm(), 0.0, 1e-15);
  const double x = 0.5, r2 = x * x;
  const double expected = x * (1 + 0.0905474 * r2 - 0.26819 * r2 * r2 + 0.0950862 * r2 * r2 * r2);
  EXPECT_NEAR(cam.Distort({x, 0}).x(), expected, 1e-15);
}

TEST(Camera, RayTableMatchesUnproject) {
  const CameraModel cam = KinectV2Depth();
  const auto rays = BuildRayTable(cam);
  ASSERT_EQ(rays.size(), 512u * 424u);
  for (int v : {0, 100, 423}) {
    for (int u : {0, 256, 511}) {
      const Eigen::Vector3d p = cam.Unproject({u, v}, 2.0);
      const Eigen::Vector2f r =
          rays[static_cast<std::size_t>(v) * 512 + static_cast<std::size_t>(u)];
      EXPECT_NEAR(r.x() * 2.0, p.x(), 1e-6);
      EXPECT_NEAR(r.y() * 2.0, p.y(), 1e-6);
    }
  }
}

TEST(Camera, UndistortMapSamplesWhereTheLensImagedThePoint) {
  const CameraModel cam = KinectV2Depth();
  PinholeIntrinsics ideal = cam.intrinsics;
  const UndistortMap map = BuildUndistortMap(cam, ideal);
  ASSERT_EQ(map.src_x.size(), 512u * 424u);
  // A point seen at ideal pixel (u, v) is imaged by the real lens at map(u, v).
  for (int v : {10, 212, 400}) {
    for (int u : {10, 255, 500}) {
      const Eigen::Vector3d p((u - ideal.cx) / ideal.fx, (v - ideal.cy) / ideal.fy, 1.0);
      const Eigen::Vector2d real = cam.Project(p);
      const std::size_t i = static_cast<std::size_t>(v) * 512 + static_cast<std::size_t>(u);
      EXPECT_NEAR(map.src_x[i], real.x(), 1e-3);
      EXPECT_NEAR(map.src_y[i], real.y(), 1e-3);
    }
  }
  // Remapping an image whose value encodes its column reproduces the map's nearest column.
  Image<std::uint16_t> src(512, 424);
  for (int y = 0; y < 424; ++y)
    for (int x = 0; x < 512; ++x) src(x, y) = static_cast<std::uint16_t>(x);
  Image<std::uint16_t> dst;
  RemapNearest(src.view(), map, dst);
  const std::size_t i = static_cast<std::size_t>(200) * 512 + 300;
  EXPECT_EQ(dst(300, 200), static_cast<std::uint16_t>(std::lround(map.src_x[i])));
}

TEST(Camera, FromFovGivesTheFieldOfView) {
  const PinholeIntrinsics k = PinholeIntrinsics::FromFov(512, 424, 70.6, 60.0);
  EXPECT_NEAR(2 * std::atan(256.0 / k.fx) * 180 / M_PI, 70.6, 1e-9);
  EXPECT_NEAR(2 * std::atan(212.0 / k.fy) * 180 / M_PI, 60.0, 1e-9);
  EXPECT_DOUBLE_EQ(k.cx, 255.5);
}

TEST(Camera, ValidateNamesTheFieldAndValue) {
  PinholeIntrinsics k{640, 480, -3.0, 500.0, 320, 240};
  auto st = k.Validate();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().message, "fx: -3 is not a positive focal length");
  k = {0, 480, 500, 500, 320, 240};
  ASSERT_FALSE(k.Validate());
  EXPECT_EQ(k.Validate().error().message, "image size 0 x 480 is not a usable size");
  k = {640, 480, 500, 500, std::nan(""), 240};
  EXPECT_EQ(k.Validate().error().message, "cx: nan is not a finite value");
}

}  // namespace
}  // namespace telemesh
