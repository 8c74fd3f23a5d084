// The image texture modes on a synthetic plane: UVs, the best-view choice, vertex splitting, gains,
// the atlas's gutters and the preview renderer.
#include "telemesh/texture/texture.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include <cstdio>

#include "plane_scene.hpp"
#include "telemesh/eval/image_metrics.hpp"
#include "telemesh/texture/render.hpp"
#include "telemesh/texture/sampling.hpp"

namespace telemesh::texture {
namespace {

using testing::Camera;
using testing::Plane;
using testing::RenderPlane;

Eigen::Vector3f Texel(const ColorImage& img, const Eigen::Vector2f& uv) {
  return SampleBilinear(img, uv.x() * static_cast<float>(img.width()) - 0.5f,
                        uv.y() * static_cast<float>(img.height()) - 0.5f);
}

TEST(ViewUv, LandsOnTheProjectedPixelOfItsTile) {
  const CameraModel cam = Camera();
  const UvCamera a{cam, Transform3d::Identity()};
  const UvCamera b{cam, Transform3d::FromAxisAngle({0, 1, 0}, -0.3, {0.5, 0, 0.1})};
  const PinholeIntrinsics sizes[] = {cam.intrinsics, cam.intrinsics, cam.intrinsics};
  const TileLayout layout = MakeTileLayout(sizes);
  ASSERT_EQ(layout.columns, 2);
  ASSERT_EQ(layout.rows, 2);
  const Eigen::Vector3f p(0.1f, -0.05f, 2.0f);
  for (std::size_t index : {std::size_t{0}, std::size_t{1}, std::size_t{2}}) {
    const UvCamera& c = index == 1 ? b : a;
    const Eigen::Vector2d px = cam.Project(c.T_world_color.Inverse() * p.cast<double>());
    const Eigen::Vector2f uv = ViewUv(c, index, layout, p);
    const double x =
        static_cast<double>(uv.x()) * layout.width() - 0.5 - static_cast<double>(index % 2) * 320;
    const double y =
        static_cast<double>(uv.y()) * layout.height() - 0.5 - static_cast<double>(index / 2) * 240;
    EXPECT_NEAR(x, px.x(), 1e-3) << index;
    EXPECT_NEAR(y, px.y(), 1e-3) << index;
  }
}

TEST(TextureFromViews, TexelAtEachUvIsTheCameraPixel) {
  TriangleMesh mesh = Plane();
  const CameraModel cam = Camera();
  const Transform3d A = Transform3d::Identity();
  const Transform3d B = Transform3d::FromAxisAngle({0, 1, 0}, -0.5236, {1.0, 0, 0.268});
  ColorImage ca, cb;
  DepthImage da, db;
  RenderPlane(cam, A, ca, da, {}, {}, true);
  RenderPlane(cam, B, cb, db, {}, {}, true);
  const ColorView views[] = {{&ca, &cam, A, &da, cam.intrinsics, A},
                             {&cb, &cam, B, &db, cam.intrinsics, B}};
  ColorImage texture;
  const ViewTextureStats stats = TextureFromViews(mesh, views, {}, {}, Parallel(2), texture);
  ASSERT_EQ(texture.width(), 640);
  ASSERT_EQ(texture.height(), 240);
  ASSERT_EQ(mesh.uvs.size(), mesh.positions.size());
  ASSERT_EQ(mesh.source_camera.size(), mesh.positions.size());
  EXPECT_TRUE(mesh.colors.empty());
  EXPECT_GT(stats.triangles_seen, mesh.triangles.size() * 9 / 10);
  double worst = 0;
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    const std::uint8_t c = mesh.source_camera[i];
    ASSERT_LT(c, 2);
    const Transform3d& T = c == 0 ? A : B;
    const ColorImage& img = c == 0 ? ca : cb;
    const Eigen::Vector2d px = cam.Project(T.Inverse() * mesh.positions[i].cast<double>());
    if (!cam.InImage(px)) continue;
    const Eigen::Vector3f expected =
        SampleBilinear(img, static_cast<float>(px.x()), static_cast<float>(px.y()));
    worst = std::max(worst, static_cast<double>((Texel(texture, mesh.uvs[i]) - expected).norm()));
  }
  EXPECT_LT(worst, 0.5);
}

TEST(TextureFromViews, BestViewIsTheFrontalOne) {
  TriangleMesh mesh = Plane();
  const CameraModel cam = Camera();
  // A straight on at 2 m; B 30 degrees round and 3 m from the plane's centre.
  const Transform3d A = Transform3d::FromAxisAngle({0, 1, 0}, 0.0, {0.1, 0, 0});
  const Transform3d B = Transform3d::FromAxisAngle({0, 1, 0}, -0.5236, {1.5, 0, -0.598});
  ColorImage ca, cb;
  DepthImage da, db;
  RenderPlane(cam, A, ca, da, {0, 255, 0}, {0, 255, 0});
  RenderPlane(cam, B, cb, db, {9, 9, 9}, {9, 9, 9});
  // B first, so that a tie or an index mix-up would show.
  const ColorView views[] = {{&cb, &cam, B, &db, cam.intrinsics, B, Eigen::Vector3f::Ones(), 0},
                             {&ca, &cam, A, &da, cam.intrinsics, A, Eigen::Vector3f::Ones(), 1}};
  ColorImage texture;
  const ViewTextureStats stats = TextureFromViews(mesh, views, {}, {}, Parallel(1), texture);
  std::size_t both = 0, frontal = 0;
  for (const Triangle& t : mesh.triangles) {
    bool b_sees = true;
    for (std::uint32_t v : t) {
      b_sees = b_sees && cam.InImage(cam.Project(B.Inverse() * mesh.positions[v].cast<double>()));
    }
    if (!b_sees) continue;
    ++both;
    frontal += mesh.source_camera[t[0]] == 1;
  }
  EXPECT_GT(both, 500u);
  EXPECT_EQ(frontal, both);
  EXPECT_EQ(stats.triangles_per_camera[1], mesh.triangles.size());
  EXPECT_EQ(stats.vertices_added, 0u);
}

// Two cameras 20 degrees either side of a bumpy plane see each triangle about equally well, so
// per-triangle best views flip back and forth with the bumps; the seam term of the choice keeps
// the views in patches (fewer split vertices: less to stream, fewer seams to see), and every
// triangle still takes a view that sees it whole.
TEST(TextureFromViews, SeamWeightKeepsViewsInPatches) {
  const CameraModel cam = Camera();
  const Transform3d A = Transform3d::FromAxisAngle({0, 1, 0}, 0.349, {-0.684, 0, 0.121});
  const Transform3d B = Transform3d::FromAxisAngle({0, 1, 0}, -0.349, {0.684, 0, 0.121});
  ColorImage ca, cb;
  DepthImage da, db;
  RenderPlane(cam, A, ca, da, {0, 255, 0}, {0, 255, 0});
  RenderPlane(cam, B, cb, db, {100, 100, 100}, {100, 100, 100});
  const ColorView views[] = {{&ca, &cam, A, &da, cam.intrinsics, A},
                             {&cb, &cam, B, &db, cam.intrinsics, B}};
  const auto run = [&](float seam_weight, std::size_t& seen_whole) {
    TriangleMesh mesh = Plane();
    std::uint32_t h = 12345;
    for (Eigen::Vector3f& p : mesh.positions) {  // +-3 mm bumps, inside the depth tolerance
      h = h * 1664525u + 1013904223u;
      p.z() += 0.006f * (static_cast<float>(h >> 8) / 16777216.0f - 0.5f);
    }
    mesh.normals.clear();
    VertexColorConfig config;
    config.seam_weight = seam_weight;
    ColorImage texture;
    const ViewTextureStats stats = TextureFromViews(mesh, views, {}, config, Parallel(2), texture);
    seen_whole = 0;
    for (const Triangle& t : mesh.triangles) {
      const std::uint8_t k = mesh.source_camera[t[0]];
      const Transform3d& T = k == 0 ? A : B;
      bool sees = true;
      for (std::uint32_t v : t)
        sees = sees && cam.InImage(cam.Project(T.Inverse() * mesh.positions[v].cast<double>()));
      seen_whole += sees;
    }
    EXPECT_EQ(seen_whole, mesh.triangles.size()) << "seam weight " << seam_weight;
    return stats.vertices_added;
  };
  std::size_t whole0 = 0, whole1 = 0;
  const std::size_t flips = run(0.0f, whole0), patches = run(0.5f, whole1);
  std::printf("split vertices: %zu per-triangle best view, %zu with the seam term\n", flips,
              patches);
  EXPECT_GT(flips, 200u);  // the bumps do make the best view flip
  EXPECT_LT(patches * 3, flips);
}

TEST(TextureFromViews, SplitsVerticesOnlyWhereTheCameraChanges) {
  TriangleMesh mesh = Plane();
  const std::size_t before = mesh.positions.size();
  const CameraModel cam = Camera();
  const Transform3d A = Transform3d::Identity();
  const Transform3d B = Transform3d::FromAxisAngle({0, 1, 0}, -0.5236, {1.0, 0, 0.268});
  ColorImage ca, cb;
  DepthImage da, db;
  RenderPlane(cam, A, ca, da, {0, 255, 0}, {0, 255, 0});
  RenderPlane(cam, B, cb, db, {100, 100, 100}, {100, 100, 100});
  for (int v = 0; v < da.height(); ++v)
    for (int u = 0; u < da.width() / 2 - 10; ++u) da.raw(u, v) = 1000;  // occluder in A
  const ColorView views[] = {{&ca, &cam, A, &da, cam.intrinsics, A},
                             {&cb, &cam, B, &db, cam.intrinsics, B}};
  ColorImage texture;
  const ViewTextureStats stats = TextureFromViews(mesh, views, {}, {}, Parallel(2), texture);
  EXPECT_GT(stats.triangles_per_camera[0], 500u);
  EXPECT_GT(stats.triangles_per_camera[1], 500u);
  // Where the choice changes, along about one grid line of 41 vertices (it may zig-zag).
  EXPECT_GE(stats.vertices_added, 30u);
  EXPECT_LE(stats.vertices_added, 3u * 41u);
  EXPECT_EQ(mesh.positions.size(), before + stats.vertices_added);
  for (const Triangle& t : mesh.triangles) {
    EXPECT_EQ(mesh.source_camera[t[0]], mesh.source_camera[t[1]]);
    EXPECT_EQ(mesh.source_camera[t[0]], mesh.source_camera[t[2]]);
  }
}

TEST(EstimateViewGains, EqualizesAnExposureDifference) {
  TriangleMesh mesh = Plane();
  const CameraModel cam = Camera();
  const Transform3d A = Transform3d::Identity();
  const Transform3d B = Transform3d::FromAxisAngle({0, 1, 0}, -0.3, {0.6, 0, 0.1});
  ColorImage ca, cb;
  DepthImage da, db;
  RenderPlane(cam, A, ca, da, {150, 100, 60}, {150, 100, 60});
  RenderPlane(cam, B, cb, db, {120, 110, 48}, {120, 110, 48});  // x (0.8, 1.1, 0.8)
  const ColorView views[] = {{&ca, &cam, A, &da, cam.intrinsics, A},
                             {&cb, &cam, B, &db, cam.intrinsics, B}};
  const auto gains = EstimateViewGains(mesh, views, {}, Parallel(2));
  ASSERT_EQ(gains.size(), 2u);
  const Eigen::Vector3f ratio = gains[1].cwiseQuotient(gains[0]);
  EXPECT_NEAR(ratio.x(), 1.25f, 0.02f);
  EXPECT_NEAR(ratio.y(), 1.0f / 1.1f, 0.02f);
  EXPECT_NEAR(ratio.z(), 1.25f, 0.03f);
  EXPECT_NEAR(gains[0].x() * gains[1].x(), 1.0f, 0.02f);  // mean 0 in log
}

TEST(BakeAtlas, GuttersKeepEveryBilinearTapOnItsOwnTriangle) {
  TriangleMesh mesh = Plane();
  const std::size_t nt = mesh.triangles.size();
  const TriangleMesh original = mesh;
  const CameraModel cam = Camera();
  const Transform3d A = Transform3d::Identity();
  ColorImage ca;
  DepthImage da;
  RenderPlane(cam, A, ca, da, {0, 0, 255}, {255, 0, 0});
  const ColorView view{&ca, &cam, A, &da, cam.intrinsics, A};
  ColorImage atlas;
  const AtlasConfig config{.size_px = 512, .gutter_px = 2};
  auto stats = BakeAtlas(mesh, std::span(&view, 1), {}, config, Parallel(2), atlas);
  ASSERT_TRUE(stats.has_value()) << stats.error().message;
  ASSERT_EQ(atlas.width(), 512);
  EXPECT_EQ(stats->cell_px, 12);  // 1600 cells of two triangles: 40 x 40 cells of 12 px
  EXPECT_EQ(stats->texels_seen, stats->texels_used);
  ASSERT_EQ(mesh.triangles.size(), nt);
  ASSERT_EQ(mesh.positions.size(), 3 * nt);
  const int cell = stats->cell_px, columns = 512 / cell;
  std::size_t taps = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const Triangle& tri = mesh.triangles[t];
    // The triangle is the original one (same corners, same winding up to rotation).
    const Eigen::Vector3f n = (mesh.positions[tri[1]] - mesh.positions[tri[0]])
                                  .cross(mesh.positions[tri[2]] - mesh.positions[tri[0]]);
    const Triangle& o = original.triangles[t];
    const Eigen::Vector3f no = (original.positions[o[1]] - original.positions[o[0]])
                                   .cross(original.positions[o[2]] - original.positions[o[0]]);
    ASSERT_GT(n.dot(no), 0) << t;
    float min_x = 1e9f, max_x = -1e9f;
    for (std::uint32_t v : tri) {
      min_x = std::min(min_x, mesh.positions[v].x());
      max_x = std::max(max_x, mesh.positions[v].x());
    }
    for (int i = 0; i <= 6; ++i)
      for (int j = 0; i + j <= 6; ++j) {
        const float b1 = static_cast<float>(i) / 6, b2 = static_cast<float>(j) / 6;
        const Eigen::Vector2f uv =
            (1 - b1 - b2) * mesh.uvs[tri[0]] + b1 * mesh.uvs[tri[1]] + b2 * mesh.uvs[tri[2]];
        const Eigen::Vector2f q = uv * 512.0f - Eigen::Vector2f(0.5f, 0.5f);
        const int x0 = static_cast<int>(std::floor(q.x())),
                  y0 = static_cast<int>(std::floor(q.y()));
        for (int dy = 0; dy <= 1; ++dy)
          for (int dx = 0; dx <= 1; ++dx) {
            const int tx = x0 + dx, ty = y0 + dy;
            ASSERT_TRUE(atlas.Contains(tx, ty));
            const int lx = tx % cell, ly = ty % cell;
            const std::size_t owner =
                2 * static_cast<std::size_t>((ty / cell) * columns + tx / cell) +
                (lx + ly + 1 < cell ? 0 : 1);
            ASSERT_EQ(owner, t) << "triangle " << t << " taps texel " << tx << "," << ty;
            const Rgb8 c = atlas(tx, ty);
            if (min_x > 0.02f) {
              EXPECT_EQ(c.r, 255) << t;
            }
            if (max_x < -0.02f) {
              EXPECT_EQ(c.b, 255) << t;
            }
            ++taps;
          }
      }
  }
  EXPECT_EQ(taps, nt * 28 * 4);
}

TEST(BakeAtlas, RefusesATooSmallAtlasAndLeavesTheMesh) {
  TriangleMesh mesh = Plane();
  const std::size_t nv = mesh.positions.size();
  const CameraModel cam = Camera();
  ColorImage ca;
  DepthImage da;
  RenderPlane(cam, Transform3d::Identity(), ca, da, {0, 0, 255}, {255, 0, 0});
  const ColorView view{&ca, &cam,           Transform3d::Identity(),
                       &da, cam.intrinsics, Transform3d::Identity()};
  ColorImage atlas;
  auto stats = BakeAtlas(mesh, std::span(&view, 1), {}, {.size_px = 128, .gutter_px = 2},
                         Parallel(1), atlas);
  ASSERT_FALSE(stats.has_value());
  EXPECT_EQ(stats.error().code, ErrorCode::kOutOfRange);
  EXPECT_NE(stats.error().message.find("3200 triangles"), std::string::npos)
      << stats.error().message;
  EXPECT_NE(stats.error().message.find("128 px"), std::string::npos) << stats.error().message;
  EXPECT_EQ(mesh.positions.size(), nv);
}

TEST(RenderMesh, AtlasTexturedPlaneLooksLikeTheCameraImage) {
  TriangleMesh mesh = Plane();
  const CameraModel cam = Camera();
  const Transform3d A = Transform3d::Identity();
  ColorImage ca;
  DepthImage da;
  RenderPlane(cam, A, ca, da, {}, {}, true);
  const ColorView view{&ca, &cam, A, &da, cam.intrinsics, A};
  ColorImage atlas, rendered;
  MaskImage covered;
  ASSERT_TRUE(
      BakeAtlas(mesh, std::span(&view, 1), {}, {.size_px = 1024}, Parallel(2), atlas).has_value());
  RenderMesh(mesh, &atlas, cam.intrinsics, A, rendered, covered);
  std::size_t on = 0;
  for (std::uint8_t m : covered.pixels()) on += m != 0;
  // The plane spans 1 m at 2 m: 1 / 2 * fx = 139 px by 1 / 2 * fy = 145 px.
  EXPECT_GT(on, 19000u);
  EXPECT_LT(on, 21000u);
  auto db = eval::Psnr(rendered.view(), ca.view(), covered.view());
  ASSERT_TRUE(db.has_value());
  EXPECT_GT(*db, 35.0);
}

TEST(ComputeReceiverUvs, RejectsABadCameraIndex) {
  TriangleMesh mesh = Plane(2);
  mesh.source_camera.assign(mesh.positions.size(), 0);
  mesh.source_camera[4] = 3;
  const UvCamera cams[] = {{Camera(), Transform3d::Identity()}};
  const Status st = ComputeReceiverUvs(mesh, cams);
  ASSERT_FALSE(st.has_value());
  EXPECT_NE(st.error().message.find("vertex 4 has source_camera 3"), std::string::npos)
      << st.error().message;
  mesh.source_camera.pop_back();
  EXPECT_FALSE(ComputeReceiverUvs(mesh, cams).has_value());
}

TEST(TextureMode, ParsesTheFourModes) {
  for (const char* name : {"none", "vertex", "views", "atlas"}) {
    auto m = ParseTextureMode(name);
    ASSERT_TRUE(m.has_value()) << name;
    EXPECT_EQ(TextureModeName(*m), name);
  }
  auto bad = ParseTextureMode("uv");
  ASSERT_FALSE(bad.has_value());
  EXPECT_NE(bad.error().message.find("'uv' is not one of vertex, views, atlas, none"),
            std::string::npos);
}

}  // namespace
}  // namespace telemesh::texture
