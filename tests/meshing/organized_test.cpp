#include "telemesh/meshing/organized.hpp"

#include <cmath>

#include <gtest/gtest.h>

namespace telemesh::meshing {
namespace {

PinholeIntrinsics Small() { return PinholeIntrinsics::FromFov(64, 48, 70.6, 60.0); }

DepthImage Constant(const PinholeIntrinsics& k, std::uint16_t mm) {
  DepthImage d;
  d.raw = Image<std::uint16_t>(k.width, k.height, mm);
  return d;
}

TEST(OrganizedMesh, PlaneIsFullyTriangulatedAndFacesTheCamera) {
  const PinholeIntrinsics k = Small();
  const DepthImage d = Constant(k, 2000);
  TriangleMesh mesh;
  OrganizedScratch scratch;
  AppendDepthGridMesh(d, k, Transform3d::Identity(), nullptr, {}, 3, mesh, scratch);
  EXPECT_EQ(mesh.num_vertices(), 64u * 48u);
  EXPECT_EQ(mesh.num_triangles(), 2u * 63u * 47u);
  ASSERT_TRUE(mesh.Validate().has_value());
  ASSERT_EQ(mesh.source_camera.size(), mesh.num_vertices());
  EXPECT_EQ(mesh.source_camera[0], 3);
  for (const Triangle& t : mesh.triangles) {
    const Eigen::Vector3f n = (mesh.positions[t[1]] - mesh.positions[t[0]])
                                  .cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
    EXPECT_LT(n.z(), 0.0f);  // towards the camera at the origin
  }
  // Half the pixels per axis: a quarter of the triangles, roughly.
  TriangleMesh coarse;
  AppendDepthGridMesh(d, k, Transform3d::Identity(), nullptr, {.pixel_step = 2}, kNoCamera, coarse,
                      scratch);
  EXPECT_EQ(coarse.num_triangles(), 2u * 31u * 23u);
  EXPECT_TRUE(coarse.source_camera.empty());
}

TEST(OrganizedMesh, DepthDiscontinuitiesAreNotBridged) {
  const PinholeIntrinsics k = Small();
  DepthImage d = Constant(k, 2500);
  for (int y = 10; y < 40; ++y)
    for (int x = 20; x < 44; ++x) d.raw(x, y) = 1500;  // a box in front of a wall
  d.raw(5, 5) = 0;                                     // a hole
  TriangleMesh mesh;
  OrganizedScratch scratch;
  AppendDepthGridMesh(d, k, Transform3d::Identity(), nullptr, {}, kNoCamera, mesh, scratch);
  for (const Triangle& t : mesh.triangles) {
    const float z0 = mesh.positions[t[0]].z(), z1 = mesh.positions[t[1]].z(),
                z2 = mesh.positions[t[2]].z();
    EXPECT_LT(std::max({z0, z1, z2}) - std::min({z0, z1, z2}), 0.01f);
  }
  // Every quad that lies wholly on one surface and avoids the hole is there: 2 per quad, minus the
  // quads that straddle the box's outline and the four around the hole (each keeps 1 or 0).
  const std::size_t full = 2u * 63u * 47u;
  EXPECT_GT(mesh.num_triangles(), full - 2u * (2u * (24u + 30u) + 4u) - 8u);
  EXPECT_LT(mesh.num_triangles(), full);
}

TEST(OrganizedMesh, GrazingButContinuousSurfacesStay) {
  // A floor seen at 60 degrees from its normal: neighbouring rows differ by a lot of depth, but
  // the surface is continuous and must be triangulated.
  const PinholeIntrinsics k = Small();
  DepthImage d = Constant(k, 0);
  const float tilt = 60.0f * 3.14159265f / 180.0f;
  const Eigen::Vector3f n(0, -std::cos(tilt), -std::sin(tilt));  // plane n . p = -1
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const Eigen::Vector3f ray(static_cast<float>((x - k.cx) / k.fx),
                                static_cast<float>((y - k.cy) / k.fy), 1.0f);
      const float z = -1.0f / n.dot(ray);
      if (z > 0 && z < 8) d.raw(x, y) = static_cast<std::uint16_t>(std::lround(z * 1000));
    }
  TriangleMesh mesh;
  OrganizedScratch scratch;
  AppendDepthGridMesh(d, k, Transform3d::Identity(), nullptr, {}, kNoCamera, mesh, scratch);
  std::size_t valid = 0;
  for (std::uint16_t v : d.raw.pixels()) valid += v != 0;
  ASSERT_GT(valid, 1000u);
  EXPECT_GT(static_cast<double>(mesh.num_triangles()), 1.8 * static_cast<double>(valid) * 0.95);
}

TEST(OrganizedMesh, MaskAndPoseApply) {
  const PinholeIntrinsics k = Small();
  const DepthImage d = Constant(k, 1000);
  MaskImage mask(k.width, k.height, 0);
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) mask(x, y) = 1;
  const Transform3d T = Transform3d::FromRt(Eigen::Matrix3d::Identity(), {1, 2, 3});
  TriangleMesh mesh;
  OrganizedScratch scratch;
  AppendDepthGridMesh(d, k, T, &mask, {}, kNoCamera, mesh, scratch);
  EXPECT_EQ(mesh.num_vertices(), 100u);
  EXPECT_EQ(mesh.num_triangles(), 2u * 9u * 9u);
  for (const auto& p : mesh.positions) EXPECT_NEAR(p.z(), 4.0f, 1e-5f);
  // Appending a second camera keeps the first one's vertices and indices.
  AppendDepthGridMesh(d, k, Transform3d::Identity(), &mask, {}, kNoCamera, mesh, scratch);
  EXPECT_EQ(mesh.num_vertices(), 200u);
  EXPECT_EQ(mesh.num_triangles(), 4u * 9u * 9u);
  ASSERT_TRUE(mesh.Validate().has_value());
}

}  // namespace
}  // namespace telemesh::meshing
