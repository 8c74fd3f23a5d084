#include "telemesh/harness/weld.hpp"

#include <gtest/gtest.h>

namespace telemesh::harness {
namespace {

// n x n quads of 1 cm from `origin` as a triangle soup (every triangle its own three vertices, as
// PCL's marching cubes writes them), each copy of a corner moved by up to `jitter_m` per axis.
TriangleMesh Soup(int n, const Eigen::Vector3f& origin, float jitter_m) {
  TriangleMesh m;
  int copy = 0;
  const auto corner = [&](int x, int y) {
    const float j = jitter_m * static_cast<float>(copy++ % 7 - 3) / 3.0f;  // -1 .. 1 of jitter
    m.positions.push_back(origin + Eigen::Vector3f(0.01f * static_cast<float>(x) + j,
                                                   0.01f * static_cast<float>(y) - j, j));
    return static_cast<std::uint32_t>(m.positions.size() - 1);
  };
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      m.triangles.push_back({corner(x, y), corner(x + 1, y), corner(x + 1, y + 1)});
      m.triangles.push_back({corner(x, y), corner(x + 1, y + 1), corner(x, y + 1)});
    }
  }
  return m;
}

// The corners sit on multiples of 1 cm, which are cell faces of the weld's grid, so the copies of
// one corner fall on both sides of a face: they still weld.
TEST(WeldPositions, WeldsCopiesWithinTheTolerance) {
  const TriangleMesh soup = Soup(10, Eigen::Vector3f::Zero(), 0.3e-6f);
  ASSERT_EQ(soup.positions.size(), 600u);
  const TriangleMesh welded = WeldPositions(soup, 1e-6);
  EXPECT_EQ(welded.positions.size(), 121u);  // 11 x 11 corners
  ASSERT_EQ(welded.triangles.size(), 200u);
  for (std::size_t t = 0; t < soup.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f a = soup.positions[soup.triangles[t][static_cast<std::size_t>(k)]];
      const Eigen::Vector3f b = welded.positions[welded.triangles[t][static_cast<std::size_t>(k)]];
      EXPECT_LE((a - b).cwiseAbs().maxCoeff(), 1e-6f);
    }
  }
}

TEST(WeldPositions, KeepsPositionsFartherApartThanTheTolerance) {
  TriangleMesh m;
  m.positions = {{0.1f, 0.2f, 0.3f}, {0.1f + 5e-6f, 0.2f, 0.3f}, {0.1f, 0.2f, 0.3f + 0.8e-6f}};
  m.triangles = {{0, 1, 2}};
  const TriangleMesh welded = WeldPositions(m, 1e-6);
  EXPECT_EQ(welded.positions.size(), 2u);  // the third is the first; the second stays
  EXPECT_EQ(welded.triangles[0], (Triangle{0, 1, 0}));
}

// A 200-triangle sheet and an 18-triangle fragment 1 m away, both soups: the sheet stays whole,
// the fragment goes (under 50 triangles), and so do its vertices.
TEST(CleanedCopy, WeldsThenDropsSmallComponents) {
  TriangleMesh m = Soup(10, Eigen::Vector3f::Zero(), 0.3e-6f);
  const TriangleMesh fragment = Soup(3, Eigen::Vector3f(1, 0, 0), 0.3e-6f);
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  m.positions.insert(m.positions.end(), fragment.positions.begin(), fragment.positions.end());
  for (Triangle t : fragment.triangles)
    m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});

  const TriangleMesh cleaned = CleanedCopy(m, 50);
  EXPECT_EQ(cleaned.triangles.size(), 200u);
  EXPECT_EQ(cleaned.positions.size(), 121u);
  for (const Eigen::Vector3f& p : cleaned.positions) EXPECT_LT(p.x(), 0.5f);
  // Without welding, every soup triangle would be a component of its own and all would go.
  const TriangleMesh kept = CleanedCopy(m, 10);
  EXPECT_EQ(kept.triangles.size(), 218u);
  EXPECT_EQ(kept.positions.size(), 121u + 16u);
}

}  // namespace
}  // namespace telemesh::harness
