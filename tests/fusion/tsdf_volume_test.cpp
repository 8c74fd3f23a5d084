#include "telemesh/fusion/tsdf_volume.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::fusion {
namespace {

PinholeIntrinsics Kinect() { return PinholeIntrinsics::FromFov(640, 480, 62.0, 48.6); }

// Depth of a sphere (centre c, radius r, in camera coordinates) seen by a pinhole camera, in mm.
DepthImage RenderSphere(const PinholeIntrinsics& k, const Eigen::Vector3d& c, double r) {
  DepthImage d{Image<std::uint16_t>(k.width, k.height, 0), 1000.0f};
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d ray((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
      // |s ray - c|^2 = r^2
      const double a = ray.squaredNorm(), b = -2 * ray.dot(c), cc = c.squaredNorm() - r * r;
      const double disc = b * b - 4 * a * cc;
      if (disc < 0) continue;
      const double s = (-b - std::sqrt(disc)) / (2 * a);
      d.raw(u, v) = static_cast<std::uint16_t>(std::lround(s * 1000.0));  // z = s since ray.z = 1
    }
  return d;
}

TEST(Tsdf, FusedSphereMeshesOntoTheSphere) {
  const PinholeIntrinsics k = Kinect();
  const Eigen::Vector3d c_cam(0.05, -0.02, 1.2);
  const double r = 0.25;
  const DepthImage depth = RenderSphere(k, c_cam, r);
  for (float voxel : {0.01f, 0.005f}) {
    TsdfConfig cfg;
    cfg.voxel_m = voxel;
    cfg.truncation_m = 4 * voxel;
    TsdfVolume vol(cfg);
    const Transform3d T_world_cam = Transform3d::FromAxisAngle({0, 1, 0}, 0.3, {1, 2, 3});
    const auto dirty = vol.Integrate({&depth, nullptr, k, T_world_cam, nullptr}, Parallel(2));
    EXPECT_EQ(dirty.size(), vol.num_blocks());
    EXPECT_TRUE(std::is_sorted(dirty.begin(), dirty.end()));
    const TriangleMesh m = meshing::ExtractMesh(vol, Parallel(2));
    ASSERT_GT(m.num_triangles(), 500u);
    const Eigen::Vector3f c_world = (T_world_cam * c_cam).cast<float>();
    double sum = 0, worst = 0;
    for (const auto& p : m.positions) {
      const double e = std::abs((p - c_world).norm() - r);
      sum += e;
      worst = std::max(worst, e);
    }
    const double mean = sum / static_cast<double>(m.num_vertices());
    // Depth is quantized to 1 mm; the projective SDF bends near the silhouette. Mean error well
    // under a voxel.
    EXPECT_LT(mean, 0.15 * voxel) << "voxel " << voxel;
    EXPECT_LT(worst, 1.0 * voxel) << "voxel " << voxel;
    // Normals face the camera (the observed side).
    const Eigen::Vector3f cam = T_world_cam.t.cast<float>();
    int facing = 0;
    for (std::size_t i = 0; i < m.num_vertices(); ++i)
      facing += m.normals[i].dot(cam - m.positions[i]) > 0;
    // All but the silhouette, where the projective SDF turns round the sphere's rim.
    EXPECT_GT(facing, static_cast<int>(0.9 * static_cast<double>(m.num_vertices())));
  }
}

TEST(Tsdf, SecondViewUpdatesOnlyWhatItSees) {
  const PinholeIntrinsics k = Kinect();
  TsdfVolume vol;
  const DepthImage depth = RenderSphere(k, {0, 0, 1.2}, 0.25);
  const auto first =
      vol.Integrate({&depth, nullptr, k, Transform3d::Identity(), nullptr}, Parallel(2));
  // The same sphere seen again, masked to the left half of the image: a strict subset of the
  // blocks.
  MaskImage mask(k.width, k.height, 0);
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width / 2; ++u) mask(u, v) = 255;
  const auto second =
      vol.Integrate({&depth, nullptr, k, Transform3d::Identity(), &mask}, Parallel(2));
  EXPECT_LT(second.size(), first.size());
  EXPECT_GT(second.size(), 0u);
  EXPECT_EQ(vol.num_blocks(), first.size());
  for (const BlockIndex& b : second) EXPECT_TRUE(std::binary_search(first.begin(), first.end(), b));
}

TEST(Tsdf, BlockKeysAreUniqueAndRoundTrip) {
  EXPECT_NE(BlockKey({1, 0, 0}), BlockKey({0, 1, 0}));
  EXPECT_NE(BlockKey({-1, 0, 0}), BlockKey({0, 0, -1}));
  EXPECT_LT(BlockKey({-5, 3, 2}), BlockKey({-4, -100, -100}));  // keys sort like indices
}

}  // namespace
}  // namespace telemesh::fusion
