// Write -> read round trips (exact for PLY, PCD, GLB) and the point-cloud readers on real files.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/lidar.hpp"
#include "telemesh/io/obj.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/trajectory.hpp"

namespace telemesh::io {
namespace {

TriangleMesh SampleMesh() {
  TriangleMesh m;
  const int n = 40;
  for (int i = 0; i < n; ++i) {
    const float a = 0.1f * static_cast<float>(i);
    m.positions.emplace_back(std::cos(a) * 1.2345678f, std::sin(a) / 3.0f,
                             1e-7f * static_cast<float>(i) - 2.5f);
    m.normals.push_back(Eigen::Vector3f(std::cos(a), std::sin(a), 0.3f).normalized());
    m.colors.push_back({static_cast<std::uint8_t>(i * 6), static_cast<std::uint8_t>(255 - i), 7});
    m.uvs.emplace_back(static_cast<float>(i) / n, 1.0f / 3.0f + static_cast<float>(i) * 0.01f);
    m.source_camera.push_back(static_cast<std::uint8_t>(i % 3));
  }
  for (std::uint32_t i = 0; i + 2 < static_cast<std::uint32_t>(n); ++i)
    m.triangles.push_back({i, i + 1, i + 2});
  return m;
}

void ExpectSameMesh(const TriangleMesh& a, const TriangleMesh& b) {
  EXPECT_EQ(a.positions, b.positions);
  EXPECT_EQ(a.normals, b.normals);
  EXPECT_EQ(a.colors, b.colors);
  EXPECT_EQ(a.uvs, b.uvs);
  EXPECT_EQ(a.triangles, b.triangles);
}

TEST(Ply, MeshRoundTripIsExact) {
  const TriangleMesh m = SampleMesh();
  auto bytes = EncodePly(m);
  ASSERT_TRUE(bytes);
  auto back = DecodePly(*bytes);
  ASSERT_TRUE(back) << back.error().message;
  ExpectSameMesh(m, back->mesh);
  EXPECT_EQ(back->mesh.source_camera, m.source_camera);
  EXPECT_TRUE(back->has_faces);
}

TEST(Ply, CloudRoundTripIsExactWithLabels) {
  PointCloud c;
  for (int i = 0; i < 10; ++i) {
    c.positions.emplace_back(static_cast<float>(i) / 7.0f, -1.0f, 3.0f);
    c.colors.push_back({1, 2, static_cast<std::uint8_t>(i)});
    c.labels.push_back(static_cast<std::uint8_t>(i * 20));
  }
  auto bytes = EncodePly(c);
  ASSERT_TRUE(bytes);
  auto back = DecodePly(*bytes);
  ASSERT_TRUE(back) << back.error().message;
  const PointCloud b = PlyToCloud(*back);
  EXPECT_EQ(b.positions, c.positions);
  EXPECT_EQ(b.colors, c.colors);
  EXPECT_EQ(b.labels, c.labels);
  EXPECT_FALSE(back->has_faces);
}

TEST(Ply, ReadsAsciiAndBigEndianWithPolygons) {
  const std::string ascii =
      "ply\nformat ascii 1.0\ncomment quad\nelement vertex 4\nproperty float x\nproperty float "
      "y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 "
      "255\n0 1 0.5 9 9 9\n"
      "4 0 1 2 3\n";
  auto a = DecodePly(std::span(reinterpret_cast<const std::uint8_t*>(ascii.data()), ascii.size()));
  ASSERT_TRUE(a) << a.error().message;
  ASSERT_EQ(a->mesh.triangles.size(), 2u);  // the quad as a fan
  EXPECT_EQ(a->mesh.triangles[1], (Triangle{0, 2, 3}));
  EXPECT_EQ(a->mesh.colors[1], (Rgb8{0, 255, 0}));
  EXPECT_FLOAT_EQ(a->mesh.positions[3].z(), 0.5f);

  std::string be =
      "ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
      "property double z\nend_header\n";
  auto put_be = [&](const void* p, std::size_t n) {
    const auto* b = static_cast<const char*>(p);
    for (std::size_t i = 0; i < n; ++i) be.push_back(b[n - 1 - i]);
  };
  const float x = 1.5f, y = -2.25f;
  const double z = 1e-3;
  put_be(&x, 4);
  put_be(&y, 4);
  put_be(&z, 8);
  auto b = DecodePly(std::span(reinterpret_cast<const std::uint8_t*>(be.data()), be.size()));
  ASSERT_TRUE(b) << b.error().message;
  EXPECT_EQ(b->mesh.positions[0], Eigen::Vector3f(1.5f, -2.25f, 1e-3f));
}

PcdCloud SamplePcd(bool organized) {
  PcdCloud p;
  p.width = organized ? 4 : 12;
  p.height = organized ? 3 : 1;
  for (int i = 0; i < 12; ++i) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    if (organized && i % 5 == 0)
      p.cloud.positions.emplace_back(nan, nan, nan);
    else
      p.cloud.positions.emplace_back(static_cast<float>(i) / 3.0f, -static_cast<float>(i) * 1e-5f,
                                     1.0f + 1e-7f * static_cast<float>(i));
    p.cloud.normals.push_back(Eigen::Vector3f(1, static_cast<float>(i), 2).normalized());
    p.cloud.colors.push_back({static_cast<std::uint8_t>(i * 20), static_cast<std::uint8_t>(200 - i),
                              static_cast<std::uint8_t>(i)});
    p.cloud.labels.push_back(static_cast<std::uint8_t>(i));
    p.intensity.push_back(static_cast<float>(i) * 0.125f + 1e-6f);
  }
  p.viewpoint = Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.5, 0, 0));
  return p;
}

// Bitwise equality, so NaN points compare equal to themselves.
template <typename T>
bool SameBits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

class PcdRoundTrip : public ::testing::TestWithParam<std::tuple<PcdEncoding, bool>> {};

TEST_P(PcdRoundTrip, IsExact) {
  const auto [encoding, organized] = GetParam();
  const PcdCloud p = SamplePcd(organized);
  auto bytes = EncodePcd(p, encoding);
  ASSERT_TRUE(bytes) << bytes.error().message;
  auto back = DecodePcd(*bytes);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->width, p.width);
  EXPECT_EQ(back->height, p.height);
  EXPECT_EQ(back->encoding, encoding);
  EXPECT_TRUE(SameBits(back->cloud.positions, p.cloud.positions));
  EXPECT_TRUE(SameBits(back->cloud.normals, p.cloud.normals));
  EXPECT_EQ(back->cloud.colors, p.cloud.colors);
  EXPECT_EQ(back->cloud.labels, p.cloud.labels);
  EXPECT_EQ(back->intensity, p.intensity);
  EXPECT_NEAR(back->viewpoint.t.x(), 0.5, 1e-12);
}

INSTANTIATE_TEST_SUITE_P(AllEncodings, PcdRoundTrip,
                         ::testing::Combine(::testing::Values(PcdEncoding::kAscii,
                                                              PcdEncoding::kBinary,
                                                              PcdEncoding::kBinaryCompressed),
                                            ::testing::Bool()));

TEST(Pcd, ReadsRealCompressedOrganizedAndAsciiClouds) {
  TELEMESH_REQUIRE_DATA(dir, "pcl_organized_scenes");
  auto mug = ReadPcd(dir / "table_scene_mug_stereo_textured.pcd");
  ASSERT_TRUE(mug) << mug.error().message;
  EXPECT_EQ(mug->width, 640);
  EXPECT_EQ(mug->height, 480);
  EXPECT_EQ(DropNonFinite(mug->cloud).size(), 209280u);  // SOURCE.md: 209,280 finite
  EXPECT_EQ(mug->cloud.colors.size(), 307200u);
  TELEMESH_REQUIRE_DATA(meshes, "reference_meshes");
  auto bun = ReadPcd(meshes / "pcl_bun0.pcd");
  ASSERT_TRUE(bun) << bun.error().message;
  EXPECT_EQ(bun->cloud.size(), 397u);
  EXPECT_EQ(bun->cloud.normals.size(), 397u);
}

TEST(Glb, RoundTripIsExactWithTexture) {
  const TriangleMesh m = SampleMesh();
  ColorImage tex(16, 8);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 16; ++x)
      tex(x, y) = {static_cast<std::uint8_t>(x * 16), static_cast<std::uint8_t>(y * 30), 99};
  auto bytes = EncodeGlb(m, &tex);
  ASSERT_TRUE(bytes) << bytes.error().message;
  EXPECT_EQ(std::memcmp(bytes->data(), "glTF", 4), 0);
  auto back = DecodeGlb(*bytes);
  ASSERT_TRUE(back) << back.error().message;
  ExpectSameMesh(m, back->mesh);
  EXPECT_EQ(back->texture, tex);
  // Points only: mode POINTS, no indices.
  TriangleMesh pts = m;
  pts.triangles.clear();
  auto pb = EncodeGlb(pts);
  ASSERT_TRUE(pb);
  auto pback = DecodeGlb(*pb);
  ASSERT_TRUE(pback) << pback.error().message;
  ExpectSameMesh(pts, pback->mesh);
}

TEST(Obj, WriteThenReadKeepsGeometryAndTexture) {
  telemesh::testing::ScratchDir tmp;
  const TriangleMesh m = SampleMesh();
  ColorImage tex(4, 4, Rgb8{5, 6, 7});
  ASSERT_TRUE(WriteObj(tmp.path() / "mesh.obj", m, &tex));
  EXPECT_TRUE(std::filesystem::exists(tmp.path() / "mesh.mtl"));
  EXPECT_TRUE(std::filesystem::exists(tmp.path() / "mesh.png"));
  auto back = ReadObj(tmp.path() / "mesh.obj");
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->material_library, "mesh.mtl");
  EXPECT_EQ(back->mesh.positions, m.positions);  // shortest round-trip decimal text
  EXPECT_EQ(back->mesh.triangles, m.triangles);
  ASSERT_EQ(back->mesh.uvs.size(), m.uvs.size());
  for (std::size_t i = 0; i < m.uvs.size(); ++i)
    EXPECT_NEAR(back->mesh.uvs[i].y(), m.uvs[i].y(), 1e-6f);
}

// fuzz_obj found this: a face that uses vertices before a later `v` line has colours left the
// colour array short.
TEST(Obj, ColoursOnLaterVerticesKeepAttributesSized) {
  auto r = ParseObj("v 0 0 0\nv 1 0 0\nvt 0 0\nf 1/1 2/1 1/1\nv 0 1 0 1 0 0\nf 1/1 2/1 3/1\n",
                    "late.obj");
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->mesh.Validate());
  ASSERT_EQ(r->mesh.colors.size(), r->mesh.positions.size());
  EXPECT_EQ(r->mesh.colors.back(), (Rgb8{255, 0, 0}));
}

TEST(Obj, ReadsReferenceMeshes) {
  TELEMESH_REQUIRE_DATA(dir, "reference_meshes");
  auto bunny = ReadObj(dir / "stanford-bunny.obj");
  ASSERT_TRUE(bunny) << bunny.error().message;
  EXPECT_EQ(bunny->mesh.num_vertices(), 35947u);
  EXPECT_EQ(bunny->mesh.num_triangles(), 69451u);
  auto spot = ReadObj(dir / "spot.obj");
  ASSERT_TRUE(spot) << spot.error().message;
  EXPECT_EQ(spot->obj_vertices, 2930u);
  EXPECT_EQ(spot->mesh.num_triangles(), 5856u);
  EXPECT_FALSE(spot->mesh.uvs.empty());
}

TEST(TumTrajectory, RoundTripKeepsTimestampsExactly) {
  std::vector<TimedPose> poses;
  for (int i = 0; i < 5; ++i) {
    TimedPose p;
    p.t_ns = 1305031102'175304000LL + i * 33'333'333LL;
    p.T_world_cam = Transform3d::FromAxisAngle(Eigen::Vector3d(1, 2, 3), 0.1 * i,
                                               Eigen::Vector3d(i, -0.5, 2.0));
    poses.push_back(p);
  }
  auto back = ParseTumTrajectory(FormatTumTrajectory(poses), "test");
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->size(), poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ((*back)[i].t_ns, poses[i].t_ns);
    EXPECT_LT(TranslationDistance((*back)[i].T_world_cam, poses[i].T_world_cam), 1e-12);
    EXPECT_LT(RotationAngleRad((*back)[i].T_world_cam, poses[i].T_world_cam), 1e-12);
  }
}

TEST(Lidar, KittiRoundTripAndRealScans) {
  telemesh::testing::ScratchDir tmp;
  LidarScan s;
  s.cloud.positions = {{1, 2, 3}, {-4.5f, 0.25f, 1e-3f}};
  s.intensity = {0.5f, 0.75f};
  ASSERT_TRUE(WriteKittiBin(tmp.path() / "000000.bin", s));
  auto back = ReadLidarBin(tmp.path() / "000000.bin");
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->cloud.positions, s.cloud.positions);
  EXPECT_EQ(back->intensity, s.intensity);

  TELEMESH_REQUIRE_DATA(kitti, "kitti_velodyne_6frames_patchworkpp");
  auto k = ReadLidarBin(kitti / "velodyne" / "000000.bin");
  ASSERT_TRUE(k) << k.error().message;
  EXPECT_EQ(k->cloud.size(), 124668u);
  TELEMESH_REQUIRE_DATA(nus, "nuscenes_hdl32e_1frame");
  auto n = ReadLidarBin(nus / "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin");
  ASSERT_TRUE(n) << n.error().message;
  EXPECT_EQ(n->cloud.size(), 34688u);
  EXPECT_EQ(*std::max_element(n->ring.begin(), n->ring.end()), 31);
}

}  // namespace
}  // namespace telemesh::io
