#include "telemesh/texture/vertex_color.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "plane_scene.hpp"

namespace telemesh::texture {
namespace {

using testing::Camera;
using testing::Plane;
using testing::RenderPlane;

TEST(ColorVertices, TakesTheColourAtEachVertex) {
  TriangleMesh mesh = Plane();
  const CameraModel cam = Camera();
  const Transform3d T = Transform3d::Identity();
  ColorImage color;
  DepthImage depth;
  RenderPlane(cam, T, color, depth, {0, 0, 255}, {255, 0, 0});
  const ColorView view{&color, &cam, T, &depth, cam.intrinsics, T};
  const std::size_t seen = ColorVertices(mesh, std::span(&view, 1), {}, Parallel(2));
  EXPECT_EQ(seen, mesh.positions.size());
  int right = 0;
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    const float x = mesh.positions[i].x();
    if (std::abs(x) < 0.02f) continue;  // the bilinear blend on the boundary
    const Rgb8 c = mesh.colors[i];
    if (x > 0) {
      EXPECT_EQ(c.r, 255) << i;
      ++right;
    } else {
      EXPECT_EQ(c.b, 255) << i;
    }
  }
  EXPECT_GT(right, 700);
}

TEST(ColorVertices, OccludedViewsDoNotVoteAndFrontalViewsWin) {
  TriangleMesh mesh = Plane();
  const CameraModel cam = Camera();
  // View A straight on sees green; its depth image claims something nearer in front of the left
  // half (an occluder), so it must not colour the left half. View B, 30 degrees off, sees grey.
  const Transform3d A = Transform3d::Identity();
  const Transform3d B = Transform3d::FromAxisAngle({0, 1, 0}, -0.5236, {1.0, 0, 0.268});
  ColorImage ca, cb;
  DepthImage da, db;
  RenderPlane(cam, A, ca, da, {0, 255, 0}, {0, 255, 0});
  RenderPlane(cam, B, cb, db, {100, 100, 100}, {100, 100, 100});
  for (int v = 0; v < da.height(); ++v)
    for (int u = 0; u < da.width() / 2 - 10; ++u) da.raw(u, v) = 1000;  // occluder at 1 m
  const ColorView views[] = {{&ca, &cam, A, &da, cam.intrinsics, A},
                             {&cb, &cam, B, &db, cam.intrinsics, B}};
  ColorVertices(mesh, views, {}, Parallel(1));
  int checked_left = 0, checked_right = 0;
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    const Eigen::Vector3f& p = mesh.positions[i];
    const Eigen::Vector2d pb = cam.Project(B.Inverse() * p.cast<double>());
    if (!cam.InImage(pb) || std::abs(p.y()) > 0.3f) continue;
    if (p.x() < -0.2f) {  // occluded in A: B's grey only
      EXPECT_EQ(mesh.colors[i].g, 100) << p.transpose();
      ++checked_left;
    } else if (p.x() > 0.1f) {  // both see it and blend; frontal A weighs more than B
      EXPECT_GT(mesh.colors[i].g, 150) << p.transpose();
      EXPECT_LT(mesh.colors[i].r, 60) << p.transpose();
      ++checked_right;
    }
  }
  EXPECT_GT(checked_left, 50);
  EXPECT_GT(checked_right, 50);
}

}  // namespace
}  // namespace telemesh::texture
