// The shared rasterizer: coverage against the exact pixel-centre test (no cracks between tiles,
// nothing outside), the z-test and its tie rule, row ranges, and near-plane clipping.
#include "telemesh/core/raster.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "eval/mesh_fixtures.hpp"

namespace telemesh {
namespace {

PinholeIntrinsics Camera() { return {160, 120, 150.0, 150.0, 79.5, 59.5}; }

// Whether the ray of pixel (x, y) meets triangle abc (camera coordinates) at depth >= near_z, with
// its barycentrics (Möller–Trumbore from the origin), to classify pixels as inside, outside or on
// an edge (within `edge` of one).
enum class Cover { kInside, kOutside, kEdge };
Cover PixelCover(const PinholeIntrinsics& k, int x, int y, const Eigen::Vector3f& a,
                 const Eigen::Vector3f& b, const Eigen::Vector3f& c, float near_z, double edge) {
  const Eigen::Vector3d d((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
  const Eigen::Vector3d v0 = a.cast<double>(), e1 = (b - a).cast<double>(),
                        e2 = (c - a).cast<double>();
  const Eigen::Vector3d p = d.cross(e2);
  const double det = e1.dot(p);
  const Eigen::Vector3d s = -v0, q = s.cross(e1);
  const double b1 = s.dot(p) / det, b2 = d.dot(q) / det, z = e2.dot(q) / det;
  const double m = std::min({b1, b2, 1.0 - b1 - b2});
  if (z < near_z) return Cover::kOutside;
  if (m > edge) return Cover::kInside;
  if (m < -edge) return Cover::kOutside;
  return Cover::kEdge;
}

TEST(Raster, TiledSquareIsCoveredWithoutCracksAndNothingOutside) {
  // A 1 m square 2 m in front of the camera, tilted, in 12 x 12 cells (288 triangles).
  TriangleMesh m = eval::testing::Square(1.0f, 12);
  for (Eigen::Vector3f& p : m.positions)
    p = Eigen::Vector3f(p.x() - 0.45f, p.y() - 0.55f, 2.0f + 0.4f * p.x());
  const PinholeIntrinsics k = Camera();
  VisibilityBuffer vis;
  RasterizePinhole(m.positions, m.triangles, k, 0.05f, vis);
  int inside = 0;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      // The square as a whole: its two corner triangles span it.
      const Eigen::Vector3f &a = m.positions[0], &b = m.positions[12],
                            &c = m.positions[13 * 13 - 1], &d = m.positions[13 * 12];
      const Cover c1 = PixelCover(k, x, y, a, b, c, 0.05f, 1e-6);
      const Cover c2 = PixelCover(k, x, y, a, c, d, 0.05f, 1e-6);
      const std::uint32_t id = vis.id(x, y);
      if (c1 == Cover::kInside || c2 == Cover::kInside) {
        ++inside;
        ASSERT_NE(id, kNoTriangle) << x << " " << y;  // no crack
        // The id is the triangle the pixel's ray meets.
        const Triangle& t = m.triangles[id];
        EXPECT_NE(PixelCover(k, x, y, m.positions[t[0]], m.positions[t[1]], m.positions[t[2]],
                             0.05f, 1e-6),
                  Cover::kOutside);
        // 1/z of the plane z = 2 + 0.4 (x_world + 0.45) along the pixel's ray.
        const double rx = (x - k.cx) / k.fx;
        const double z = 2.18 / (1.0 - 0.4 * rx);
        EXPECT_NEAR(vis.inv_z[static_cast<std::size_t>(y * k.width + x)], 1.0 / z, 1e-6);
      } else if (c1 == Cover::kOutside && c2 == Cover::kOutside) {
        ASSERT_EQ(id, kNoTriangle) << x << " " << y;
      }
    }
  EXPECT_GT(inside, 3000);
}

TEST(Raster, NearerWinsInEitherOrderAndTiesKeepTheFirst) {
  std::vector<float> inv_z(16 * 16, 0.0f);
  std::vector<std::uint32_t> ids(16 * 16, kNoTriangle);
  const VisibilityTarget g{16, 16, inv_z.data(), ids.data()};
  const auto tri = [](double iz) {
    return std::array<ScreenVertex, 3>{{{-1, -1, iz}, {40, -1, iz}, {-1, 40, iz}}};
  };
  const auto far = tri(0.25), near = tri(0.5);
  RasterTriangle(far[0], far[1], far[2], 7, 0, 16, g);
  RasterTriangle(near[0], near[1], near[2], 8, 0, 16, g);
  RasterTriangle(far[0], far[1], far[2], 9, 0, 16, g);
  RasterTriangle(near[0], near[1], near[2], 10, 0, 16, g);  // a tie with 8
  for (std::size_t i = 0; i < ids.size(); ++i) {
    ASSERT_EQ(ids[i], 8u);
    ASSERT_EQ(inv_z[i], 0.5f);
  }
}

TEST(Raster, DrawsOnlyTheGivenRows) {
  std::vector<float> inv_z(20 * 20, 0.0f);
  std::vector<std::uint32_t> ids(20 * 20, kNoTriangle);
  const VisibilityTarget g{20, 20, inv_z.data(), ids.data()};
  RasterTriangle({-5, -5, 1}, {60, -5, 1}, {-5, 60, 1}, 3, 4, 9, g);
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 20; ++x)
      ASSERT_EQ(ids[static_cast<std::size_t>(y * 20 + x)], y >= 4 && y < 9 ? 3u : kNoTriangle);
}

TEST(Raster, ClipNearKeepsThePartInFront) {
  const float near_z = 0.1f;
  Eigen::Vector3f out[4];
  const Eigen::Vector3f front[3] = {{0, 0, 1}, {1, 0, 2}, {0, 1, 3}};
  ASSERT_EQ(ClipNear(front, near_z, out), 3);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(out[i], front[i]);
  const Eigen::Vector3f one_behind[3] = {{0, 0, -1}, {1, 0, 1}, {0, 1, 1}};
  ASSERT_EQ(ClipNear(one_behind, near_z, out), 4);
  int on_plane = 0;
  for (const Eigen::Vector3f& p : out) {
    EXPECT_GE(p.z(), near_z - 1e-7f);
    if (std::abs(p.z() - near_z) < 1e-6f) ++on_plane;
  }
  EXPECT_EQ(on_plane, 2);
  // The crossing of edge (0,0,-1)-(1,0,1) with z = 0.1 is at x = 0.55.
  EXPECT_NEAR(out[0].x(), 0.55f, 1e-6f);
  const Eigen::Vector3f two_behind[3] = {{0, 0, -1}, {1, 0, -1}, {0, 1, 1}};
  EXPECT_EQ(ClipNear(two_behind, near_z, out), 3);
  const Eigen::Vector3f behind[3] = {{0, 0, -1}, {1, 0, -1}, {0, 1, 0.05f}};
  EXPECT_EQ(ClipNear(behind, near_z, out), 0);
}

// A floor passing under the camera and behind it: drawn as its clipped part, exactly where the
// pixels' rays meet it in front of the near plane.
TEST(Raster, TriangleCrossingTheNearPlaneCoversWhatItsRaysHit) {
  const PinholeIntrinsics k = Camera();
  const std::vector<Eigen::Vector3f> cam = {{-3, 0.5f, -2}, {3, 0.5f, -2}, {0, 0.5f, 6}};
  const std::vector<Triangle> tris = {{0, 1, 2}};
  VisibilityBuffer vis;
  RasterizePinhole(cam, tris, k, 0.05f, vis);
  int covered = 0;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const Cover c = PixelCover(k, x, y, cam[0], cam[1], cam[2], 0.05f, 1e-5);
      if (c == Cover::kEdge) continue;
      ASSERT_EQ(vis.id(x, y) == 0u, c == Cover::kInside) << x << " " << y;
      covered += c == Cover::kInside;
    }
  EXPECT_GT(covered, 4000);
}

}  // namespace
}  // namespace telemesh
