// Point extraction against ground truth: back-projected points on the simulator's exact surface,
// depth-grid normals against the true face normals, colour registration into a separate colour
// camera with a known pattern, and the colour z-buffer's occlusion test.
#include "telemesh/preprocess/points.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "telemesh/core/bvh.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::preprocess {
namespace {

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// The studio's noise-free depth at 0.1 mm units (the writer's millimetres would add up to 0.5 mm of
// quantization, the size of the tolerance).
DepthImage FineDepth(const DepthImageM& m) {
  DepthImage d{Image<std::uint16_t>(m.width(), m.height()), 10000.0f};
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      d.raw(x, y) = static_cast<std::uint16_t>(std::lround(m(x, y) * 10000.0f));
  return d;
}

TEST(PointExtraction, DistortedDepthBackProjectsOntoTheTrueSurfaceWithNormals) {
  const Parallel pool(2);
  sim::StudioConfig cfg;  // front-back kinect-v2, with its lens distortion
  cfg.noise = false;
  cfg.color = sim::ColorMode::kNone;
  auto studio = sim::Studio::Create(cfg, pool);
  ASSERT_TRUE(studio) << studio.error().ToString();
  FrameSet set;
  sim::StudioTruth truth;
  ASSERT_TRUE((*studio)->Render(0, pool, set, &truth));
  TriangleMesh mesh;
  sim::SceneToMesh((*studio)->scene().geometry, mesh);
  const TriangleBvh bvh(mesh);
  const auto& labels = (*studio)->scene().geometry.labels;
  ASSERT_FALSE((*studio)->true_rig().sensors[0].depth_camera.distortion.IsZero());

  for (std::size_t cam = 0; cam < set.frames.size(); ++cam) {
    const SensorCalibration& sensor = (*studio)->true_rig().sensors[cam];
    PointExtractor extractor(sensor);
    RGBDFrame frame;
    frame.depth = FineDepth(truth.views[cam].depth);
    PointCloud cloud;
    extractor.Extract(frame, truth.T_world_depth[cam].cast<float>(), {}, pool, cloud);
    ASSERT_GT(cloud.size(), 100000u) << cam;
    ASSERT_EQ(cloud.normals.size(), cloud.size());
    std::vector<double> dist, angle_room;
    const Eigen::Vector3f eye = truth.T_world_depth[cam].t.cast<float>();
    for (std::size_t k = 0; k < cloud.size(); k += 7) {
      const ClosestPoint c = bvh.Closest(cloud.positions[k]);
      dist.push_back(c.distance);
      if (labels[c.triangle] != kBodyIndexNone || cloud.normals[k].isZero()) continue;
      const Triangle& t = mesh.triangles[c.triangle];
      Eigen::Vector3f n = (mesh.positions[t[1]] - mesh.positions[t[0]])
                              .cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
      n.normalize();
      if (n.dot(eye - cloud.positions[k]) < 0) n = -n;
      angle_room.push_back(
          std::acos(std::clamp(static_cast<double>(n.dot(cloud.normals[k])), -1.0, 1.0)) * 180.0 /
          std::numbers::pi);
      // Every normal faces its camera.
      EXPECT_GT(cloud.normals[k].dot(eye - cloud.positions[k]), 0.0f);
    }
    EXPECT_LT(Quantile(dist, 0.5), 0.1e-3) << cam;
    EXPECT_LT(Quantile(dist, 0.999), 0.5e-3) << cam;
    ASSERT_GT(angle_room.size(), 5000u);
    EXPECT_LT(Quantile(angle_room, 0.5), 1.0) << cam;
    EXPECT_LT(Quantile(angle_room, 0.9), 4.0) << cam;
  }
}

TEST(PointExtraction, StrideAndMaskKeepTheRightPixels) {
  const Parallel pool(2);
  SensorCalibration s;
  s.depth_camera.intrinsics = PinholeIntrinsics::FromFov(40, 30, 60, 45);
  s.color_camera = s.depth_camera;
  RGBDFrame f;
  f.depth = {Image<std::uint16_t>(40, 30, 1500), 1000.0f};
  f.mask = MaskImage(40, 30, 0);
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 40; ++x) f.mask(x, y) = 2;
  PointExtractor ex(s);
  PointCloud c;
  PointExtractionConfig cfg;
  cfg.stride = 2;
  ex.Extract(f, Transform3f::Identity(), cfg, pool, c);
  EXPECT_EQ(c.size(), 20u * 15u);
  cfg.foreground_only = true;
  ex.Extract(f, Transform3f::Identity(), cfg, pool, c);
  EXPECT_EQ(c.size(), 20u * 5u);
  for (std::size_t k = 0; k < c.size(); ++k) EXPECT_EQ(c.labels[k], 2);
  for (const auto& p : c.positions) EXPECT_NEAR(p.z(), 1.5f, 1e-6f);
  cfg.max_depth_m = 1.4;  // the gate removes everything
  ex.Extract(f, Transform3f::Identity(), cfg, pool, c);
  EXPECT_EQ(c.size(), 0u);
}

// A smooth colour pattern painted on the plane z = 2 m of the depth camera's frame.
Rgb8 Pattern(const Eigen::Vector3d& X) {
  auto ch = [](double v) {
    return static_cast<std::uint8_t>(std::lround(128 + 100 * std::sin(v)));
  };
  return {ch(12 * X.x()), ch(14 * X.y()), ch(9 * (X.x() + X.y()))};
}

struct ColourRig {
  SensorCalibration sensor;
  RGBDFrame frame;
};

// Depth camera 80 x 60 and colour camera 200 x 150 (both distorted), 6 cm apart; a plane at 2 m
// with, optionally, a square patch at 1 m in front of part of it.
ColourRig MakeColourRig(bool patch) {
  ColourRig r;
  SensorCalibration& s = r.sensor;
  s.depth_camera.intrinsics = PinholeIntrinsics::FromFov(80, 60, 70, 55);
  s.depth_camera.distortion.k1 = 0.08;
  s.depth_camera.distortion.k2 = -0.1;
  s.color_camera.intrinsics = PinholeIntrinsics::FromFov(200, 150, 80, 62);
  s.color_camera.distortion.k1 = -0.05;
  s.color_camera.distortion.p1 = 0.002;
  s.T_color_depth = Transform3d::FromAxisAngle(Eigen::Vector3d(0, 1, 0), 0.02, {-0.06, 0.005, 0.0});
  const auto rays = BuildRayTable(s.depth_camera);
  auto in_patch = [](const Eigen::Vector3d& X) {
    return std::abs(X.x()) < 0.15 && std::abs(X.y()) < 0.15;
  };
  r.frame.depth = {Image<std::uint16_t>(80, 60), 1000.0f};
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      const Eigen::Vector2f ray = rays[static_cast<std::size_t>(y * 80 + x)];
      const bool front = patch && in_patch(Eigen::Vector3d(ray.x(), ray.y(), 1.0));
      r.frame.depth.raw(x, y) = front ? 1000 : 2000;
    }
  // Colour: each colour pixel's ray (undistorted through the colour lens) hits the plane or the
  // patch; the patch is pure blue.
  const Transform3d T_depth_color = s.T_color_depth.Inverse();
  r.frame.color = ColorImage(200, 150);
  const CameraModel& cc = s.color_camera;
  for (int v = 0; v < 150; ++v)
    for (int u = 0; u < 200; ++u) {
      const Eigen::Vector2d xy = cc.Undistort(
          {(u - cc.intrinsics.cx) / cc.intrinsics.fx, (v - cc.intrinsics.cy) / cc.intrinsics.fy});
      const Eigen::Vector3d o = T_depth_color.t, d = T_depth_color.Rotate({xy.x(), xy.y(), 1.0});
      const Eigen::Vector3d hit_patch = o + d * ((1.0 - o.z()) / d.z());
      if (patch && in_patch(hit_patch)) {
        r.frame.color(u, v) = {0, 0, 255};
        continue;
      }
      r.frame.color(u, v) = Pattern(o + d * ((2.0 - o.z()) / d.z()));
    }
  return r;
}

TEST(PointExtraction, ColourRegistrationSamplesTheTexelThroughTheExtrinsics) {
  const Parallel pool(2);
  ColourRig r = MakeColourRig(false);
  PointExtractor ex(r.sensor);
  PointCloud c;
  ex.Extract(r.frame, Transform3f::Identity(), {}, pool, c);
  ASSERT_EQ(c.colors.size(), c.size());
  auto errors = [&](const PointCloud& cloud) {
    std::vector<double> e;
    for (std::size_t k = 0; k < cloud.size(); ++k) {
      if (cloud.colors[k] == Rgb8{}) continue;  // outside the colour view
      const Rgb8 want = Pattern(cloud.positions[k].cast<double>());
      e.push_back(
          std::max({std::abs(want.r - cloud.colors[k].r), std::abs(want.g - cloud.colors[k].g),
                    std::abs(want.b - cloud.colors[k].b)}));
    }
    return e;
  };
  const std::vector<double> e = errors(c);
  EXPECT_GT(e.size(), c.size() * 9 / 10);
  EXPECT_LE(Quantile(e, 1.0), 3.0);
  // Without the extrinsics the same sampler lands on the wrong texels.
  ColourRig wrong = r;
  wrong.sensor.T_color_depth = Transform3d::Identity();
  PointExtractor ex_wrong(wrong.sensor);
  ex_wrong.Extract(wrong.frame, Transform3f::Identity(), {}, pool, c);
  EXPECT_GT(Quantile(errors(c), 0.5), 10.0);
}

TEST(PointExtraction, OcclusionTestBlanksPointsTheColourCameraCannotSee) {
  const Parallel pool(2);
  ColourRig r = MakeColourRig(true);
  PointExtractor ex(r.sensor);
  PointCloud c;
  PointExtractionConfig cfg;
  ex.Extract(r.frame, Transform3f::Identity(), cfg, pool, c);
  // Without the test, background points behind the patch (as the colour camera sees it) take the
  // patch's blue.
  std::size_t blue_background = 0;
  for (std::size_t k = 0; k < c.size(); ++k)
    if (c.positions[k].z() > 1.5f && c.colors[k] == Rgb8{0, 0, 255}) ++blue_background;
  EXPECT_GT(blue_background, 10u);
  cfg.occlusion_test = true;
  ex.Extract(r.frame, Transform3f::Identity(), cfg, pool, c);
  std::size_t blue_now = 0, blanked = 0, patch_ok = 0, patch = 0;
  for (std::size_t k = 0; k < c.size(); ++k) {
    const bool background = c.positions[k].z() > 1.5f;
    if (background && c.colors[k] == Rgb8{0, 0, 255}) ++blue_now;
    if (background && c.colors[k] == Rgb8{}) ++blanked;
    if (!background) {
      ++patch;
      patch_ok += c.colors[k].b > 200 ? 1 : 0;
    }
  }
  EXPECT_LE(blue_now, blue_background / 5);
  EXPECT_GE(blanked, blue_background * 3 / 4);
  EXPECT_GE(patch_ok, patch * 8 / 10);  // the occluder itself keeps its colour
}

}  // namespace
}  // namespace telemesh::preprocess
