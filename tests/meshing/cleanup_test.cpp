#include "telemesh/meshing/cleanup.hpp"

#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "telemesh/core/mesh_normals.hpp"

namespace telemesh::meshing {
namespace {

// A closed latitude/longitude sphere of `rings` x `segments` quads plus two pole fans.
TriangleMesh UvSphere(float radius, int rings, int segments, Eigen::Vector3f centre = {0, 0, 0}) {
  TriangleMesh m;
  m.positions.push_back(centre + Eigen::Vector3f(0, 0, radius));
  for (int r = 1; r < rings; ++r) {
    const double theta = std::numbers::pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double phi = 2 * std::numbers::pi * s / segments;
      m.positions.push_back(
          centre + radius * Eigen::Vector3f(static_cast<float>(std::sin(theta) * std::cos(phi)),
                                            static_cast<float>(std::sin(theta) * std::sin(phi)),
                                            static_cast<float>(std::cos(theta))));
    }
  }
  m.positions.push_back(centre + Eigen::Vector3f(0, 0, -radius));
  const auto ring = [&](int r, int s) {
    return static_cast<std::uint32_t>(1 + (r - 1) * segments + (s % segments));
  };
  const auto south = static_cast<std::uint32_t>(m.positions.size() - 1);
  for (int s = 0; s < segments; ++s) {
    m.triangles.push_back({0, ring(1, s), ring(1, s + 1)});
    for (int r = 1; r + 1 < rings; ++r) {
      m.triangles.push_back({ring(r, s), ring(r + 1, s), ring(r + 1, s + 1)});
      m.triangles.push_back({ring(r, s), ring(r + 1, s + 1), ring(r, s + 1)});
    }
    m.triangles.push_back({ring(rings - 1, s), south, ring(rings - 1, s + 1)});
  }
  return m;
}

void Append(TriangleMesh& a, const TriangleMesh& b) {
  const auto base = static_cast<std::uint32_t>(a.positions.size());
  a.positions.insert(a.positions.end(), b.positions.begin(), b.positions.end());
  for (Triangle t : b.triangles) a.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
}

double RmsRadialError(const TriangleMesh& m, float radius) {
  double sum = 0;
  for (const auto& p : m.positions) sum += std::pow(p.norm() - radius, 2);
  return std::sqrt(sum / static_cast<double>(m.positions.size()));
}

TEST(RemoveSmallComponents, DropsIslandsAndKeepsAttributesAligned) {
  TriangleMesh mesh = UvSphere(1.0f, 20, 40);
  const std::size_t big_triangles = mesh.num_triangles();
  Append(mesh, UvSphere(0.05f, 3, 4, {3, 0, 0}));  // 16 triangles, far away
  mesh.positions.push_back({9, 9, 9});             // an unreferenced vertex
  mesh.colors.resize(mesh.positions.size());
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    mesh.colors[v] = {static_cast<std::uint8_t>(mesh.positions[v].x() > 2 ? 200 : 10), 0, 0};
  }
  MeshScratch scratch;
  const ComponentStats stats = RemoveSmallComponents(mesh, 100, scratch);
  EXPECT_EQ(stats.components, 2u);
  EXPECT_EQ(stats.removed_components, 1u);
  EXPECT_EQ(stats.removed_triangles, 16u);
  EXPECT_EQ(mesh.num_triangles(), big_triangles);
  ASSERT_TRUE(mesh.Validate().has_value());
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    EXPECT_LT(mesh.positions[v].norm(), 1.001f);
    EXPECT_EQ(mesh.colors[v].r, 10);  // colours moved with their vertices
  }
  // Nothing below the limit: nothing changes.
  const ComponentStats again = RemoveSmallComponents(mesh, 100, scratch);
  EXPECT_EQ(again.removed_triangles, 0u);
}

// The pipeline's normals (core's ComputeVertexNormals on a pool) against the serial member: one
// kernel, so equal but for the grouping of float sums.
TEST(ComputeVertexNormals, InParallelMatchesTheSerialOneAndPointsOutOfASphere) {
  const TriangleMesh sphere = UvSphere(0.5f, 90, 120);  // 21,360 triangles: the parallel path
  ASSERT_GT(sphere.num_triangles(), 8192u);
  TriangleMesh serial = sphere, parallel = sphere;
  serial.ComputeVertexNormals();
  MeshScratch scratch;
  for (int threads : {2, 3}) {
    telemesh::ComputeVertexNormals(parallel, Parallel(threads), scratch.normal_sums);
    ASSERT_EQ(parallel.normals.size(), serial.normals.size());
    double worst = 0, worst_radial = 0;
    for (std::size_t v = 0; v < serial.normals.size(); ++v) {
      worst =
          std::max(worst, static_cast<double>((parallel.normals[v] - serial.normals[v]).norm()));
      const Eigen::Vector3f radial = sphere.positions[v].normalized();
      worst_radial = std::max(worst_radial, 1.0 - radial.dot(parallel.normals[v]));
    }
    EXPECT_LT(worst, 1e-5) << threads << " threads";
    EXPECT_LT(worst_radial, 1e-3) << threads << " threads";  // outward, along the radius
  }
}

TEST(TaubinSmooth, RemovesNoiseWithoutShrinking) {
  TriangleMesh mesh = UvSphere(1.0f, 40, 80);
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0.0f, 0.01f);
  for (auto& p : mesh.positions) p *= 1.0f + noise(rng);
  const double noisy = RmsRadialError(mesh, 1.0f);
  MeshScratch scratch;
  TaubinSmooth(mesh, {.iterations = 10}, scratch);
  const double smoothed = RmsRadialError(mesh, 1.0f);
  EXPECT_LT(smoothed, noisy / 2) << "noisy " << noisy << " smoothed " << smoothed;
  double mean_radius = 0;
  for (const auto& p : mesh.positions) mean_radius += p.norm();
  mean_radius /= static_cast<double>(mesh.positions.size());
  EXPECT_NEAR(mean_radius, 1.0, 0.005);  // plain Laplacian smoothing would shrink it far more

  // The same number of plain Laplacian steps shrinks the sphere: Taubin's mu step is what prevents
  // it.
  TriangleMesh laplace = UvSphere(1.0f, 40, 80);
  TaubinSmooth(laplace, {.iterations = 20, .lambda = 0.5f, .mu = 0.0f}, scratch);
  double laplace_radius = 0;
  for (const auto& p : laplace.positions) laplace_radius += p.norm();
  laplace_radius /= static_cast<double>(laplace.positions.size());
  EXPECT_LT(laplace_radius, mean_radius - 0.002);
}

TEST(Decimate, ReachesTheBudgetAndStaysOnTheSurface) {
  TriangleMesh mesh = UvSphere(1.0f, 80, 160);
  ASSERT_GT(mesh.num_triangles(), 25000u);
  MeshScratch scratch;
  const std::size_t kept = Decimate(mesh, {.target_triangles = 2000, .max_error = 0.05f}, scratch);
  EXPECT_EQ(kept, mesh.num_triangles());
  EXPECT_LE(kept, 2000u);
  EXPECT_GT(kept, 1000u);
  ASSERT_TRUE(mesh.Validate().has_value());
  for (const auto& p : mesh.positions) EXPECT_NEAR(p.norm(), 1.0f, 1e-4f);  // vertices are a subset
  // Area of the simplified sphere within 3 % of 4 pi.
  EXPECT_NEAR(mesh.Area(), 4 * std::numbers::pi, 0.03 * 4 * std::numbers::pi);
  // A tiny error bound stops it early.
  TriangleMesh strict = UvSphere(1.0f, 80, 160);
  const std::size_t strict_kept =
      Decimate(strict, {.target_triangles = 2000, .max_error = 1e-5f}, scratch);
  EXPECT_GT(strict_kept, 10000u);
}

}  // namespace
}  // namespace telemesh::meshing
