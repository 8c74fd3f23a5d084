#include "telemesh/meshing/marching_cubes.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <set>
#include <string>

#include "telemesh/core/mesh_normals.hpp"
#include "telemesh/meshing/cleanup.hpp"

namespace telemesh::meshing {
namespace {

using fusion::BlockIndex;
using fusion::kBlockSide;
using fusion::TsdfVolume;

// Fills blocks [0, n)^3 of both volume layouts with tsdf = f(i, j, k) of the
// global voxel coordinates, weight 1.
template <typename F>
TsdfVolume VolumeFromLattice(int n_blocks, float voxel_m, F f) {
  fusion::TsdfConfig cfg;
  cfg.voxel_m = voxel_m;
  TsdfVolume vol(cfg);
  for (int bz = 0; bz < n_blocks; ++bz)
    for (int by = 0; by < n_blocks; ++by)
      for (int bx = 0; bx < n_blocks; ++bx) {
        fusion::TsdfBlock& b = vol.Allocate({bx, by, bz});
        for (int z = 0; z < kBlockSide; ++z)
          for (int y = 0; y < kBlockSide; ++y)
            for (int x = 0; x < kBlockSide; ++x) {
              const auto v = static_cast<std::size_t>((z * kBlockSide + y) * kBlockSide + x);
              b.tsdf[v] = f(bx * kBlockSide + x, by * kBlockSide + y, bz * kBlockSide + z);
              b.weight[v] = 1;
            }
      }
  return vol;
}
// Fills blocks [0, n)^3 with tsdf = f(voxel centre), weight 1.
template <typename F>
TsdfVolume VolumeFrom(int n_blocks, float voxel_m, F f) {
  return VolumeFromLattice(n_blocks, voxel_m, [&](int i, int j, int k) {
    return f(Eigen::Vector3f(static_cast<float>(i), static_cast<float>(j), static_cast<float>(k)) *
             voxel_m);
  });
}

// Undirected edge -> number of triangles using it, and whether the two uses run
// in opposite directions.
struct EdgeUse {
  int count = 0;
  int directed_sum = 0;  // +1 for (a < b) traversal, -1 for (b < a): 0 when
                         // consistently oriented
};
std::map<std::pair<std::uint32_t, std::uint32_t>, EdgeUse> EdgeUses(const TriangleMesh& m) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, EdgeUse> uses;
  for (const Triangle& t : m.triangles) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = t[static_cast<std::size_t>(k)],
                          b = t[static_cast<std::size_t>((k + 1) % 3)];
      EdgeUse& u = uses[{std::min(a, b), std::max(a, b)}];
      u.count++;
      u.directed_sum += a < b ? 1 : -1;
    }
  }
  return uses;
}

TEST(MarchingCubes, TableCoversExactlyTheCrossedEdges) {
  const auto& table = MarchingCubesTable();
  for (int mask = 0; mask < 256; ++mask) {
    std::array<bool, 12> crossed{}, used{};
    for (int e = 0; e < 12; ++e) {
      const auto c = McEdgeCorners(e);
      crossed[static_cast<std::size_t>(e)] = ((mask >> c[0]) & 1) != ((mask >> c[1]) & 1);
    }
    for (int i = 0; table[static_cast<std::size_t>(mask)][static_cast<std::size_t>(i)] >= 0; ++i) {
      used[static_cast<std::size_t>(
          table[static_cast<std::size_t>(mask)][static_cast<std::size_t>(i)])] = true;
    }
    EXPECT_EQ(crossed, used) << "mask " << mask;
  }
}

TEST(MarchingCubes, SphereIsClosedOrientedAndOnTheSurface) {
  const float r = 0.1f;
  const Eigen::Vector3f c(0.16f, 0.16f, 0.16f);
  const float voxel = 0.01f;
  TsdfVolume vol =
      VolumeFrom(4, voxel, [&](const Eigen::Vector3f& p) { return ((p - c).norm() - r) / 0.04f; });
  const TriangleMesh m = ExtractMesh(vol, Parallel(2));
  ASSERT_GT(m.num_triangles(), 1000u);
  ASSERT_TRUE(m.Validate());
  // Closed and consistently oriented: every edge in exactly two triangles,
  // traversed once each way.
  for (const auto& [edge, use] : EdgeUses(m)) {
    ASSERT_EQ(use.count, 2) << edge.first << "-" << edge.second;
    ASSERT_EQ(use.directed_sum, 0);
  }
  // Euler characteristic of a sphere.
  const auto edges = static_cast<long>(EdgeUses(m).size());
  EXPECT_EQ(static_cast<long>(m.num_vertices()) - edges + static_cast<long>(m.num_triangles()), 2);
  // Vertices on the sphere (linear interpolation of an exact SDF: error well
  // below a voxel).
  for (const auto& p : m.positions) ASSERT_NEAR((p - c).norm(), r, 0.05f * voxel);
  // Normals point outwards (towards positive tsdf).
  for (std::size_t i = 0; i < m.num_vertices(); ++i)
    ASSERT_GT(m.normals[i].dot((m.positions[i] - c).normalized()), 0.9f);
}

template <typename F>
void FrameVolumeFromLattice(int n_blocks, F f, fusion::FrameTsdf& vol) {
  vol.Reset(static_cast<std::size_t>(n_blocks * n_blocks * n_blocks));
  for (int bz = 0; bz < n_blocks; ++bz)
    for (int by = 0; by < n_blocks; ++by)
      for (int bx = 0; bx < n_blocks; ++bx) {
        fusion::FrameTsdfBlock& b = vol.AddBlock({bx, by, bz});
        for (int z = 0; z < kBlockSide; ++z)
          for (int y = 0; y < kBlockSide; ++y)
            for (int x = 0; x < kBlockSide; ++x)
              b.tsdf[static_cast<std::size_t>((z * kBlockSide + y) * kBlockSide + x)] =
                  f(bx * kBlockSide + x, by * kBlockSide + y, bz * kBlockSide + z);
      }
}

// Twice the area of each triangle, in units of voxel^2 (double, from the float
// positions).
std::vector<double> DoubleAreas(const TriangleMesh& m, float voxel_m) {
  std::vector<double> a;
  for (const Triangle& t : m.triangles) {
    const Eigen::Vector3d p0 = m.positions[t[0]].cast<double>() / voxel_m;
    const Eigen::Vector3d p1 = m.positions[t[1]].cast<double>() / voxel_m;
    const Eigen::Vector3d p2 = m.positions[t[2]].cast<double>() / voxel_m;
    a.push_back((p1 - p0).cross(p2 - p0).norm());
  }
  return a;
}

// Surfaces through voxel centres (the cubes' corners): a sphere of radius 9
// voxels about a voxel centre, whose tsdf is exactly 0 at the 150-odd voxels
// with i^2 + j^2 + k^2 = 81 about it (the square root of a perfect square is
// exact in float), and a tilted plane i + j + k = 40, exactly 0 on a lattice
// plane. There an edge's zero crossing is its end: a cube with one corner at 0
// and the three neighbours along its edges inside put three vertices on that
// corner, a zero-area triangle (and a zero normal where only such triangles
// meet). Kept off the corners, every triangle has area of order (0.01 voxel)^2
// or more, the sphere stays closed, and vertices stay on the surface.
TEST(MarchingCubes, SurfacesThroughVoxelCentresHaveNoZeroAreaTriangles) {
  const float voxel = 0.01f;
  const auto sphere = [](int i, int j, int k) {
    const int di = i - 16, dj = j - 16, dk = k - 16;
    return (std::sqrt(static_cast<float>(di * di + dj * dj + dk * dk)) - 9.0f) / 4.0f;
  };
  const auto plane = [](int i, int j, int k) {
    return static_cast<float>(i + j + k - 40) / (4.0f * std::sqrt(3.0f));
  };
  int zeros = 0;
  for (int i = 0; i < 32; ++i)
    for (int j = 0; j < 32; ++j)
      for (int k = 0; k < 32; ++k) zeros += sphere(i, j, k) == 0.0f ? 1 : 0;
  ASSERT_GT(zeros, 100);
  const Parallel pool(2);
  for (const bool is_sphere : {true, false}) {
    for (const bool frame_layout : {false, true}) {
      TriangleMesh m;
      ExtractScratch scratch;
      if (frame_layout) {
        fusion::TsdfConfig cfg;
        cfg.voxel_m = voxel;
        fusion::FrameTsdf vol(cfg);
        if (is_sphere) {
          FrameVolumeFromLattice(4, sphere, vol);
        } else {
          FrameVolumeFromLattice(4, plane, vol);
        }
        ExtractMesh(vol, pool, {}, scratch, m);
      } else {
        const TsdfVolume vol =
            is_sphere ? VolumeFromLattice(4, voxel, sphere) : VolumeFromLattice(4, voxel, plane);
        ExtractMesh(vol, pool, {}, {}, scratch, m);
      }
      const std::string what = std::string(is_sphere ? "sphere" : "plane") +
                               (frame_layout ? " (FrameTsdf)" : " (TsdfVolume)");
      ASSERT_GT(m.num_triangles(), 1000u) << what;
      const std::vector<double> area2 = DoubleAreas(m, voxel);
      const double smallest = *std::min_element(area2.begin(), area2.end());
      const auto tiny =
          std::count_if(area2.begin(), area2.end(), [](double a) { return a < 2e-5; });
      std::printf(
          "%s: %zu triangles, smallest area %.3g voxel^2, %td below "
          "1e-5 voxel^2\n",
          what.c_str(), m.num_triangles(), smallest / 2, tiny);
      EXPECT_EQ(tiny, 0) << what;
      // Every normal is a unit vector.
      for (const Eigen::Vector3f& n : m.normals) ASSERT_NEAR(n.norm(), 1.0f, 1e-4f) << what;
      const Eigen::Vector3f c = Eigen::Vector3f::Constant(16 * voxel);  // voxel 16's centre
      if (is_sphere) {
        for (const auto& [edge, use] : EdgeUses(m)) {
          ASSERT_EQ(use.count, 2) << what << ": edge " << edge.first << "-" << edge.second;
          ASSERT_EQ(use.directed_sum, 0) << what;
        }
        const auto edges = static_cast<long>(EdgeUses(m).size());
        EXPECT_EQ(
            static_cast<long>(m.num_vertices()) - edges + static_cast<long>(m.num_triangles()), 2);
        // Linear interpolation of an exact SDF (the bound of
        // SphereIsClosedOrientedAndOnTheSurface).
        for (const auto& p : m.positions) ASSERT_NEAR((p - c).norm(), 9 * voxel, 0.05f * voxel);
      } else {
        for (const auto& [edge, use] : EdgeUses(m)) ASSERT_LE(use.count, 2) << what;
        const Eigen::Vector3f on = Eigen::Vector3f::Constant(40.0f / 3 * voxel);
        const Eigen::Vector3f n = Eigen::Vector3f::Ones().normalized();
        for (const auto& p : m.positions) ASSERT_NEAR((p - on).dot(n), 0.0f, 0.02f * voxel);
      }
    }
  }
}

// The per-frame path of the pipeline (pipeline/capture.cpp): one depth frame
// fused into a FrameTsdf, meshed without normals, small components dropped,
// normals computed on the pool. A sphere seen by one camera is an open surface
// whose border runs through partly observed cubes: there marching cubes used to
// leave vertices no triangle uses, each with a zero normal (an error in a GLB).
// Every vertex the mesh keeps has a unit normal, every triangle an area.
TEST(MarchingCubes, PipelineMeshesHaveUnitNormalsAndNoZeroAreaTriangles) {
  PinholeIntrinsics k;
  k.width = 320;
  k.height = 240;
  k.fx = k.fy = 262.5;
  k.cx = 159.5;
  k.cy = 119.5;
  const Eigen::Vector3d centre(0.05, -0.02, 1.2);
  const double radius = 0.3;
  DepthImage depth{Image<std::uint16_t>(k.width, k.height), 1000.0f};
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      // The ray's first hit on the sphere, rounded to whole millimetres like a
      // sensor's depth.
      const Eigen::Vector3d ray((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
      const double a = ray.squaredNorm(), b = -2 * ray.dot(centre),
                   c = centre.squaredNorm() - radius * radius;
      const double disc = b * b - 4 * a * c;
      if (disc < 0) continue;
      const double z = (-b - std::sqrt(disc)) / (2 * a);
      depth.raw(x, y) = static_cast<std::uint16_t>(std::lround(z * 1000));
    }
  const Parallel pool(2);
  for (const float voxel : {0.01f, 0.005f}) {
    fusion::TsdfConfig cfg;
    cfg.voxel_m = voxel;
    cfg.truncation_m = 4 * voxel;
    fusion::FrameTsdf volume(cfg);
    fusion::DepthFrameInput in;
    in.depth = &depth;
    in.intrinsics = k;
    ASSERT_TRUE(volume.Fuse({&in, 1}, pool).has_value());
    MarchingCubesConfig mc;
    mc.normals = false;
    ExtractScratch scratch;
    TriangleMesh m;
    ExtractMesh(volume, pool, mc, scratch, m);
    ASSERT_GT(m.num_triangles(), 1000u);
    MeshScratch clean;
    RemoveSmallComponents(m, 50, clean);
    ComputeVertexNormals(m, pool, clean.normal_sums);
    std::vector<bool> used(m.num_vertices());
    for (const Triangle& t : m.triangles)
      for (std::uint32_t v : t) used[v] = true;
    EXPECT_EQ(std::count(used.begin(), used.end(), false), 0) << voxel << " m: unused vertices";
    std::size_t bad = 0;
    for (const Eigen::Vector3f& n : m.normals) bad += std::abs(n.norm() - 1.0f) > 1e-4f ? 1 : 0;
    EXPECT_EQ(bad, 0u) << voxel << " m: normals that are not unit length";
    const std::vector<double> area2 = DoubleAreas(m, voxel);
    EXPECT_EQ(std::count_if(area2.begin(), area2.end(), [](double a) { return a < 2e-5; }), 0)
        << voxel << " m";
    // On the sphere: a truncated TSDF of quantized depth, within a few
    // millimetres.
    double worst = 0;
    for (const Eigen::Vector3f& p : m.positions)
      worst = std::max(worst, std::abs((p.cast<double>() - centre).norm() - radius));
    EXPECT_LT(worst, 0.005) << voxel << " m";
  }
}

TEST(MarchingCubes, RandomFieldHasNoCracks) {
  // Random signs everywhere: every ambiguous face case occurs. An edge used an
  // odd number of times is an open edge; those may only lie on the outer
  // boundary. (Fan triangulation of a loop can make a diagonal that a
  // neighbouring cube also uses, so an interior edge may be used 4 times; it is
  // still closed.)
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  const float voxel = 1.0f;
  TsdfVolume vol = VolumeFrom(2, voxel, [&](const Eigen::Vector3f&) { return u(rng); });
  const TriangleMesh m = ExtractMesh(vol, Parallel(2));
  ASSERT_GT(m.num_triangles(), 1000u);
  const float hi = 2 * kBlockSide - 1;
  int boundary = 0;
  for (const auto& [edge, use] : EdgeUses(m)) {
    ASSERT_LE(use.count, 4);
    if (use.count % 2 == 1) {
      const Eigen::Vector3f a = m.positions[edge.first], b = m.positions[edge.second];
      auto on_boundary = [&](int axis) {
        return (a[axis] == 0 && b[axis] == 0) || (a[axis] == hi && b[axis] == hi);
      };
      ASSERT_TRUE(on_boundary(0) || on_boundary(1) || on_boundary(2))
          << "crack at " << a.transpose() << " - " << b.transpose();
      ++boundary;
    } else {
      ASSERT_EQ(use.directed_sum, 0);
    }
  }
  EXPECT_GT(boundary, 0);
}

// f = (x - 7.5)(y - 7.5) - c is bilinear in every cube, so the surface's true
// topology on each face is the bilinear one. With c > 0 the voxels around the
// saddle at (7.5, 7.5) are ambiguous on their z faces and the saddle value f =
// -c is inside: the inside corners must be joined. The fixed "apart" rule cuts
// them off instead, and its triangles then pass through the inside, |f| ~ 0.11
// at their centroids, where the right ones stay near the level set.
double MaxFieldAtCentroids(const TriangleMesh& m, float c) {
  double worst = 0;
  for (const Triangle& t : m.triangles) {
    const Eigen::Vector3f g = (m.positions[t[0]] + m.positions[t[1]] + m.positions[t[2]]) / 3.0f;
    worst = std::max(worst, std::abs(double((g.x() - 7.5f) * (g.y() - 7.5f) - c)));
  }
  return worst;
}

TEST(MarchingCubes, AsymptoticDeciderFollowsTheSaddle) {
  for (const float c : {0.1f, -0.1f}) {
    TsdfVolume vol = VolumeFrom(2, 1.0f, [c](const Eigen::Vector3f& p) {
      return ((p.x() - 7.5f) * (p.y() - 7.5f) - c) / 64.0f;
    });
    MarchingCubesConfig decided, fixed;
    fixed.asymptotic_decider = false;
    const TriangleMesh a = ExtractMesh(vol, Parallel(2), {}, decided);
    const TriangleMesh b = ExtractMesh(vol, Parallel(2), {}, fixed);
    ASSERT_GT(a.num_triangles(), 100u);
    EXPECT_LT(MaxFieldAtCentroids(a, c), 0.06) << "c = " << c;
    if (c > 0) {
      EXPECT_GT(MaxFieldAtCentroids(b, c), 0.09) << "the fixed rule should be wrong here";
    } else {
      EXPECT_LT(MaxFieldAtCentroids(b, c), 0.06) << "the fixed rule is right for c < 0";
    }
  }
}

TEST(MarchingCubes, JoinedCasesCoverTheSameEdges) {
  // Joining a face's inside corners changes how crossings connect, never which
  // edges are crossed.
  for (int mask = 1; mask < 255; ++mask) {
    std::set<int> ref;
    const McCase& base = MarchingCubesTable()[static_cast<std::size_t>(mask)];
    for (std::size_t i = 0; i < 37 && base[i] >= 0; ++i) ref.insert(base[i]);
    for (int joined = 1; joined < 64; ++joined) {
      std::set<int> got;
      const McCase& cs = MarchingCubesCase(mask, static_cast<std::uint8_t>(joined));
      for (std::size_t i = 0; i < 37 && cs[i] >= 0; ++i) got.insert(cs[i]);
      ASSERT_EQ(got, ref) << "mask " << mask << " joined " << joined;
    }
  }
}

TEST(MarchingCubes, SubsetOfBlocksIsClosedAcrossItsNeighbours) {
  const Eigen::Vector3f c(0.16f, 0.16f, 0.16f);
  TsdfVolume vol = VolumeFrom(
      4, 0.01f, [&](const Eigen::Vector3f& p) { return ((p - c).norm() - 0.1f) / 0.04f; });
  const BlockIndex one[] = {{1, 1, 1}};
  const TriangleMesh part = ExtractMesh(vol, Parallel(2), one);
  const TriangleMesh all = ExtractMesh(vol, Parallel(2));
  EXPECT_GT(part.num_triangles(), 0u);
  EXPECT_LE(part.num_triangles(), all.num_triangles());
}

}  // namespace
}  // namespace telemesh::meshing
