#include "telemesh/core/geometry.hpp"

#include <gtest/gtest.h>

namespace telemesh {
namespace {

TriangleMesh UnitSquare() {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

TEST(Geometry, MeshAreaAndNormals) {
  TriangleMesh m = UnitSquare();
  EXPECT_DOUBLE_EQ(m.Area(), 1.0);
  m.ComputeVertexNormals();
  ASSERT_EQ(m.normals.size(), 4u);
  for (const auto& n : m.normals) EXPECT_LT((n - Eigen::Vector3f(0, 0, 1)).norm(), 1e-6f);
  ASSERT_TRUE(m.Validate());
}

TEST(Geometry, ValidateNamesTheDefect) {
  TriangleMesh m = UnitSquare();
  m.triangles.push_back({0, 1, 4});
  ASSERT_FALSE(m.Validate());
  EXPECT_EQ(m.Validate().error().message, "triangle 2 refers to vertex 4 of 4");
  m = UnitSquare();
  m.colors.resize(3);
  EXPECT_EQ(m.Validate().error().message, "attribute colors has 3 entries for 4 vertices");
  PointCloud c;
  c.positions = {{0, 0, 0}, {0, std::numeric_limits<float>::quiet_NaN(), 0}};
  EXPECT_EQ(c.Validate().error().message, "position 1 is not finite");
}

TEST(Geometry, TransformMovesPointsAndRotatesNormals) {
  PointCloud c;
  c.positions = {{1, 0, 0}};
  c.normals = {{1, 0, 0}};
  c.Transform(Transform3d::FromAxisAngle({0, 0, 1}, M_PI / 2, {0, 0, 5}).cast<float>());
  EXPECT_LT((c.positions[0] - Eigen::Vector3f(0, 1, 5)).norm(), 1e-6f);
  EXPECT_LT((c.normals[0] - Eigen::Vector3f(0, 1, 0)).norm(), 1e-6f);
}

TEST(Geometry, BoundsAndClearKeepsCapacity) {
  PointCloud c;
  c.positions = {{1, 2, 3}, {-1, 5, 0}};
  const Aabb b = c.Bounds();
  EXPECT_EQ(b.min, Eigen::Vector3f(-1, 2, 0));
  EXPECT_EQ(b.max, Eigen::Vector3f(1, 5, 3));
  EXPECT_TRUE(b.Contains({0, 3, 1}));
  EXPECT_FALSE(b.Contains({0, 6, 1}));
  EXPECT_TRUE(Aabb{}.Empty());
  const std::size_t cap = c.positions.capacity();
  c.Clear();
  EXPECT_EQ(c.size(), 0u);
  EXPECT_EQ(c.positions.capacity(), cap);
}

}  // namespace
}  // namespace telemesh
