// The triangle BVH against brute force: exact closest points (every Voronoi region, degenerate
// triangles, the thresholded query) and the nearest ray hit (shared edges, the (t_min, t_max)
// window), on meshes that exercise each branch of the build.
#include "telemesh/core/bvh.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "eval/mesh_fixtures.hpp"

namespace telemesh {
namespace {

using eval::testing::Sphere;
using eval::testing::Square;

// Minimum distance from p to a dense barycentric grid on the triangle: an upper bound on the exact
// distance that converges to it as the grid refines.
float GridDistance(const Eigen::Vector3f& p, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                   const Eigen::Vector3f& c, int n) {
  float best = std::numeric_limits<float>::max();
  for (int i = 0; i <= n; ++i)
    for (int j = 0; i + j <= n; ++j) {
      const float u = static_cast<float>(i) / static_cast<float>(n),
                  v = static_cast<float>(j) / static_cast<float>(n);
      best = std::min(best, (a + u * (b - a) + v * (c - a) - p).norm());
    }
  return best;
}

float BruteDistance(const TriangleMesh& m, const Eigen::Vector3f& p) {
  float best = std::numeric_limits<float>::max();
  for (const Triangle& t : m.triangles) {
    const Eigen::Vector3f q =
        ClosestPointOnTriangle(p, m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]);
    best = std::min(best, (q - p).norm());
  }
  return best;
}

// The nearest t in (t_min, t_max) over every triangle (Möller–Trumbore, no edge slack).
float BruteRay(const TriangleMesh& m, const Eigen::Vector3f& o, const Eigen::Vector3f& d,
               float t_min, float t_max) {
  float best = std::numeric_limits<float>::infinity();
  for (const Triangle& t : m.triangles) {
    const Eigen::Vector3f a = m.positions[t[0]];
    const Eigen::Vector3f e1 = m.positions[t[1]] - a, e2 = m.positions[t[2]] - a;
    const Eigen::Vector3f p = d.cross(e2);
    const float det = e1.dot(p);
    if (std::abs(det) < 1e-12f) continue;
    const Eigen::Vector3f s = o - a, q = s.cross(e1);
    const float b1 = s.dot(p) / det, b2 = d.dot(q) / det, tt = e2.dot(q) / det;
    if (b1 >= 0 && b2 >= 0 && b1 + b2 <= 1 && tt > t_min && tt < t_max) best = std::min(best, tt);
  }
  return best;
}

// Triangles whose centroids grow geometrically along x: a binned SAH peels one off per level, the
// worst case for the tree's depth.
TriangleMesh GeometricChain(int n) {
  TriangleMesh m;
  float x = 1e-3f;
  for (int i = 0; i < n; ++i, x *= 1.25f) {
    const auto base = static_cast<std::uint32_t>(m.positions.size());
    m.positions.emplace_back(x, 0, 0);
    m.positions.emplace_back(x, 0.01f, 0);
    m.positions.emplace_back(x, 0, 0.01f);
    m.triangles.push_back({base, base + 1, base + 2});
  }
  return m;
}

TEST(ClosestPointOnTriangle, IsExactInEveryRegion) {
  const Eigen::Vector3f a(0, 0, 0), b(1, 0, 0), c(0.3f, 0.8f, 0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 2.0f);
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3f p(u(rng), u(rng), 0.5f * u(rng));
    const Eigen::Vector3f q = ClosestPointOnTriangle(p, a, b, c);
    const float exact = (q - p).norm();
    const float grid = GridDistance(p, a, b, c, 200);
    // The grid can only be farther; with 1/200 spacing it is within 0.005 of the truth.
    EXPECT_LE(exact, grid + 1e-5f);
    EXPECT_GE(exact, grid - 0.006f);
  }
}

TEST(ClosestPointOnTriangle, DegenerateTriangleGivesTheClosestEdgePoint) {
  const Eigen::Vector3f a(0, 0, 0), b(1, 0, 0), c(2, 0, 0);
  const Eigen::Vector3f q = ClosestPointOnTriangle({1.5f, 1.0f, 0}, a, b, c);
  EXPECT_LT((q - Eigen::Vector3f(1.5f, 0, 0)).norm(), 1e-6f);
}

TEST(TriangleBvh, ClosestMatchesBruteForceOnASphere) {
  const TriangleMesh sphere = Sphere(1.0f, 24, 48);
  const TriangleBvh bvh(sphere);
  EXPECT_EQ(bvh.size(), sphere.triangles.size());
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  for (int k = 0; k < 500; ++k) {
    const Eigen::Vector3f p(u(rng), u(rng), u(rng));
    const ClosestPoint cp = bvh.Closest(p);
    // The same float computation on the same corners: bit-equal, whichever triangle wins a tie.
    ASSERT_EQ(cp.distance, BruteDistance(sphere, p));
    ASSERT_NEAR((cp.point - p).norm(), cp.distance, 1e-5f);
    const Triangle& t = sphere.triangles[cp.triangle];
    ASSERT_EQ((ClosestPointOnTriangle(p, sphere.positions[t[0]], sphere.positions[t[1]],
                                      sphere.positions[t[2]]) -
               p)
                  .norm(),
              cp.distance);
  }
}

TEST(TriangleBvh, ClosestWithinIsExactBelowTheBound) {
  const TriangleMesh square = Square(1.0f, 10);
  const TriangleBvh bvh(square);
  EXPECT_NEAR(bvh.ClosestWithin({0.5f, 0.5f, 0.004f}, 0.01f).distance, 0.004f, 1e-7f);
  EXPECT_GE(bvh.ClosestWithin({0.5f, 0.5f, 0.5f}, 0.01f).distance, 0.01f);
}

TEST(TriangleBvh, RaysMatchBruteForceOnASphereInARoom) {
  TriangleMesh m = Sphere(0.5f, 20, 40);
  const TriangleMesh floor = Square(8.0f, 4, -1.0f, {-4.0f, -4.0f});
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  m.positions.insert(m.positions.end(), floor.positions.begin(), floor.positions.end());
  for (const Triangle& t : floor.triangles)
    m.triangles.push_back({base + t[0], base + t[1], base + t[2]});
  TriangleBvh bvh;
  bvh.Build(m.positions, m.triangles);
  std::mt19937 rng(11);
  std::normal_distribution<float> g(0.0f, 1.0f);
  int hits = 0;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Vector3f o(2.0f * g(rng), 2.0f * g(rng), 0.5f + 0.3f * g(rng));
    const Eigen::Vector3f d = Eigen::Vector3f(g(rng), g(rng), g(rng)) * 2.0f;  // not unit
    const RayHit hit = bvh.Intersect(o, d, 0.0f, 50.0f);
    const float brute = BruteRay(m, o, d, 0.0f, 50.0f);
    if (!hit.hit()) {
      ASSERT_EQ(brute, std::numeric_limits<float>::infinity()) << k;
      ASSERT_EQ(hit.t, std::numeric_limits<float>::infinity());
      continue;
    }
    ++hits;
    // Equal unless the ray grazes an edge, where the BVH's slack may find the neighbour.
    ASSERT_NEAR(hit.t, brute, 1e-5f * brute) << k;
    const Triangle& t = m.triangles[hit.triangle];
    const Eigen::Vector3f on = (1 - hit.b1 - hit.b2) * m.positions[t[0]] +
                               hit.b1 * m.positions[t[1]] + hit.b2 * m.positions[t[2]];
    ASSERT_LT((on - (o + hit.t * d)).norm(), 1e-4f) << k;
  }
  EXPECT_GT(hits, 500);
}

TEST(TriangleBvh, RaysThroughSharedEdgesAndVerticesDoNotSlipThrough) {
  const TriangleMesh square = Square(1.0f, 10);
  TriangleBvh bvh(square);
  for (const Eigen::Vector3f& v : square.positions) {
    // Aimed at every grid vertex (on up to six triangles' edges) from an oblique origin.
    const Eigen::Vector3f o(0.37f, -0.21f, 1.3f);
    const RayHit hit = bvh.Intersect(o, v - o, 0.0f, 2.0f);
    ASSERT_TRUE(hit.hit()) << v.transpose();
    EXPECT_NEAR(hit.t, 1.0f, 1e-5f);
  }
}

TEST(TriangleBvh, RayWindowExcludesHitsOutsideIt) {
  TriangleMesh m = Square(1.0f, 2, 0.0f);
  const TriangleMesh top = Square(1.0f, 2, 1.0f);
  const auto bottom = static_cast<std::uint32_t>(m.triangles.size());
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  m.positions.insert(m.positions.end(), top.positions.begin(), top.positions.end());
  for (const Triangle& t : top.triangles)
    m.triangles.push_back({base + t[0], base + t[1], base + t[2]});
  const TriangleBvh bvh(m);
  const Eigen::Vector3f o(0.4f, 0.3f, -1.0f), up(0, 0, 1);
  EXPECT_NEAR(bvh.Intersect(o, up, 0.0f, 10.0f).t, 1.0f, 1e-6f);
  EXPECT_NEAR(bvh.Intersect(o, up, 1.5f, 10.0f).t, 2.0f, 1e-6f);
  EXPECT_GE(bvh.Intersect(o, up, 1.5f, 10.0f).triangle, bottom);
  EXPECT_FALSE(bvh.Intersect(o, up, 0.0f, 0.5f).hit());
  EXPECT_FALSE(bvh.Intersect(o, -up, 0.0f, 10.0f).hit());
}

TEST(TriangleBvh, EmptyMeshMissesAndIsInfinitelyFar) {
  const TriangleBvh bvh{TriangleMesh{}};
  EXPECT_TRUE(bvh.empty());
  EXPECT_FALSE(bvh.Intersect({0, 0, 0}, {0, 0, 1}, 0.0f, 10.0f).hit());
  EXPECT_EQ(bvh.Closest({0, 0, 0}).distance, std::numeric_limits<float>::infinity());
}

// 300 copies of one triangle (coincident centroids: a leaf of up to 255, then halves) and a chain
// of geometrically spaced ones, on which the SAH splits very unevenly.
TEST(TriangleBvh, DegenerateLayoutsStayExact) {
  TriangleMesh copies_mesh = Square(1.0f, 1);
  copies_mesh.triangles.resize(1);
  for (int i = 0; i < 299; ++i) copies_mesh.triangles.push_back(copies_mesh.triangles[0]);
  const TriangleMesh& copies = copies_mesh;
  const TriangleMesh chain = GeometricChain(300);
  for (const TriangleMesh* m : {&copies, &chain}) {
    const TriangleBvh bvh(*m);
    EXPECT_EQ(bvh.size(), 300u);
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(-0.5f, 1.5f);
    std::normal_distribution<float> g(0.0f, 1.0f);
    int hits = 0;
    for (int k = 0; k < 300; ++k) {
      const Eigen::Vector3f p(u(rng), 0.02f * u(rng), 0.02f * u(rng));
      ASSERT_EQ(bvh.Closest(p).distance, BruteDistance(*m, p));
      // Rays along the chain's axis, or down onto the copies.
      Eigen::Vector3f o(-0.5f, 0.005f + 0.003f * g(rng), 0.002f + 0.001f * g(rng));
      Eigen::Vector3f d(1.0f, 0.002f * g(rng), 0.002f * g(rng));
      if (m == &copies) {
        o = Eigen::Vector3f(0.5f + 0.5f * g(rng), 0.5f + 0.5f * g(rng), 1.0f);
        d = Eigen::Vector3f(0.1f * g(rng), 0.1f * g(rng), -1.0f);
      }
      const float brute = BruteRay(*m, o, d, 0.0f, 1e30f);
      const RayHit hit = bvh.Intersect(o, d, 0.0f, 1e30f);
      ASSERT_EQ(hit.hit(), brute < 1e30f) << k;
      if (hit.hit()) {
        ++hits;
        ASSERT_NEAR(hit.t, brute, 1e-5f * brute) << k;
      }
    }
    EXPECT_GT(hits, 60);
  }
}

}  // namespace
}  // namespace telemesh
