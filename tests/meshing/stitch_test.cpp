#include "telemesh/meshing/stitch.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

namespace telemesh::meshing {
namespace {

constexpr float kDeg = std::numbers::pi_v<float> / 180.0f;

// A strip of a cylinder (radius r around z, heights 0..h) over the angles [a0, a1], triangulated
// as a grid facing outwards, tagged with `camera`.
void AppendStrip(float r, float h, float a0, float a1, int cols, int rows, std::uint8_t camera,
                 TriangleMesh& m) {
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  for (int j = 0; j <= rows; ++j)
    for (int i = 0; i <= cols; ++i) {
      const float a = a0 + (a1 - a0) * static_cast<float>(i) / static_cast<float>(cols);
      m.positions.emplace_back(r * std::cos(a), r * std::sin(a),
                               h * static_cast<float>(j) / static_cast<float>(rows));
      m.source_camera.push_back(camera);
    }
  const auto id = [&](int i, int j) {
    return base + static_cast<std::uint32_t>(j * (cols + 1) + i);
  };
  for (int j = 0; j < rows; ++j)
    for (int i = 0; i < cols; ++i) {
      // Counter-clockwise seen from outside: angle grows to the left of "up" there.
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
}

TEST(Stitch, ClosesTheSideGapsOfAFrontAndBackMesh) {
  // Front (camera 0) and back (camera 1) halves of a cylinder with 10-degree gaps at both sides
  // (3.5 cm chords at r = 0.2 m), with different point spacing, as two depth cameras would give.
  const float r = 0.2f, h = 0.5f;
  TriangleMesh m;
  AppendStrip(r, h, -85 * kDeg, 85 * kDeg, 60, 50, 0, m);
  AppendStrip(r, h, 95 * kDeg, 265 * kDeg, 45, 40, 1, m);
  StitchScratch scratch;
  const std::size_t open_before = CountBoundaryEdges(m, scratch);
  const double area_before = m.Area();
  const std::size_t added = StitchCameraBoundaries(m, {.max_gap_m = 0.05f}, scratch);
  ASSERT_TRUE(m.Validate().has_value());
  EXPECT_GT(added, 80u);
  // What stays open is the top and bottom rims (and slivers where the chains' spacing differs).
  const std::size_t rims = 2 * (60 + 45);
  const std::size_t open_after = CountBoundaryEdges(m, scratch);
  EXPECT_LT(open_after, rims + 20) << "before " << open_before;
  std::printf("open %zu -> %zu, %zu added\n", open_before, open_after, added);
  EXPECT_GT(open_before, rims + 2 * (50 + 40) - 1);
  // The bridges cover the gaps: the area grows by about 20/340 of the lateral area, and every
  // bridge triangle lies on the cylinder (chords of a 10-degree arc stay within 1 mm of it).
  const double lateral = 2 * std::numbers::pi * r * h;
  EXPECT_NEAR(m.Area() - area_before, lateral * 20.0 / 360.0, 0.1 * lateral * 20.0 / 360.0);
  for (std::size_t t = m.num_triangles() - added; t < m.num_triangles(); ++t) {
    const Triangle& tri = m.triangles[t];
    const Eigen::Vector3f c = (m.positions[tri[0]] + m.positions[tri[1]] + m.positions[tri[2]]) / 3;
    EXPECT_LT(std::abs(std::hypot(c.x(), c.y()) - r), 0.002f);
    // Oriented outwards like the strips.
    const Eigen::Vector3f n = (m.positions[tri[1]] - m.positions[tri[0]])
                                  .cross(m.positions[tri[2]] - m.positions[tri[0]]);
    EXPECT_GT(n.dot(Eigen::Vector3f(c.x(), c.y(), 0)), 0.0f);
  }
}

TEST(Stitch, LeavesGapsWiderThanTheLimitAndSingleCamerasAlone) {
  const float r = 0.2f, h = 0.5f;
  TriangleMesh m;
  AppendStrip(r, h, -70 * kDeg, 70 * kDeg, 40, 30, 0, m);
  AppendStrip(r, h, 110 * kDeg, 250 * kDeg, 40, 30, 1, m);  // 40-degree gaps: 13.7 cm
  StitchScratch scratch;
  EXPECT_EQ(StitchCameraBoundaries(m, {.max_gap_m = 0.05f}, scratch), 0u);
  TriangleMesh one;
  AppendStrip(r, h, -70 * kDeg, 250 * kDeg, 80, 30, 0, one);
  EXPECT_EQ(StitchCameraBoundaries(one, {.max_gap_m = 0.05f}, scratch), 0u);
}

}  // namespace
}  // namespace telemesh::meshing
