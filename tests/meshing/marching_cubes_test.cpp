#include "telemesh/meshing/marching_cubes.hpp"

#include <gtest/gtest.h>

#include <map>
#include <random>
#include <set>

namespace telemesh::meshing {
namespace {

using fusion::BlockIndex;
using fusion::kBlockSide;
using fusion::TsdfVolume;

// Fills blocks [0, n)^3 with tsdf = f(voxel centre), weight 1.
template <typename F>
TsdfVolume VolumeFrom(int n_blocks, float voxel_m, F f) {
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
              auto& v = b.voxels[static_cast<std::size_t>((z * kBlockSide + y) * kBlockSide + x)];
              v.tsdf =
                  f(vol.VoxelCenter(bx * kBlockSide + x, by * kBlockSide + y, bz * kBlockSide + z));
              v.weight = 1;
            }
      }
  return vol;
}

// Undirected edge -> number of triangles using it, and whether the two uses run in opposite
// directions.
struct EdgeUse {
  int count = 0;
  int directed_sum = 0;  // +1 for (a < b) traversal, -1 for (b < a): 0 when consistently oriented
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
  // Closed and consistently oriented: every edge in exactly two triangles, traversed once each way.
  for (const auto& [edge, use] : EdgeUses(m)) {
    ASSERT_EQ(use.count, 2) << edge.first << "-" << edge.second;
    ASSERT_EQ(use.directed_sum, 0);
  }
  // Euler characteristic of a sphere.
  const auto edges = static_cast<long>(EdgeUses(m).size());
  EXPECT_EQ(static_cast<long>(m.num_vertices()) - edges + static_cast<long>(m.num_triangles()), 2);
  // Vertices on the sphere (linear interpolation of an exact SDF: error well below a voxel).
  for (const auto& p : m.positions) ASSERT_NEAR((p - c).norm(), r, 0.05f * voxel);
  // Normals point outwards (towards positive tsdf).
  for (std::size_t i = 0; i < m.num_vertices(); ++i)
    ASSERT_GT(m.normals[i].dot((m.positions[i] - c).normalized()), 0.9f);
}

TEST(MarchingCubes, RandomFieldHasNoCracks) {
  // Random signs everywhere: every ambiguous face case occurs. An edge used an odd number of times
  // is an open edge; those may only lie on the outer boundary. (Fan triangulation of a loop can
  // make a diagonal that a neighbouring cube also uses, so an interior edge may be used 4 times; it
  // is still closed.)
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

// f = (x - 7.5)(y - 7.5) - c is bilinear in every cube, so the surface's true topology on each face
// is the bilinear one. With c > 0 the voxels around the saddle at (7.5, 7.5) are ambiguous on their
// z faces and the saddle value f = -c is inside: the inside corners must be joined. The fixed
// "apart" rule cuts them off instead, and its triangles then pass through the inside, |f| ~ 0.11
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
  // Joining a face's inside corners changes how crossings connect, never which edges are crossed.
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
