#include "telemesh/meshing/block_mesh_store.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <vector>

#include "support/sphere_view.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::meshing {
namespace {

using fusion::BlockIndex;

// A triangle as its three corners, rotated so the smallest corner comes first (orientation kept).
using Corners = std::array<std::array<float, 3>, 3>;
std::vector<Corners> SortedTriangles(const TriangleMesh& m) {
  std::vector<Corners> out;
  out.reserve(m.triangles.size());
  for (const Triangle& t : m.triangles) {
    Corners c;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f& p = m.positions[t[static_cast<std::size_t>(k)]];
      c[static_cast<std::size_t>(k)] = {p.x(), p.y(), p.z()};
    }
    const auto first = std::min_element(c.begin(), c.end()) - c.begin();
    std::rotate(c.begin(), c.begin() + first, c.end());
    out.push_back(c);
  }
  std::sort(out.begin(), out.end());
  return out;
}

double WorstCornerDistance(const std::vector<Corners>& a, const std::vector<Corners>& b) {
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t k = 0; k < 3; ++k)
      for (std::size_t d = 0; d < 3; ++d)
        worst = std::max(worst, static_cast<double>(std::abs(a[i][k][d] - b[i][k][d])));
  return worst;
}

std::vector<testing::SphereView> Views() {
  const PinholeIntrinsics k = testing::KinectV2Depth();
  std::vector<testing::SphereView> views;
  for (double eye : {-2.0, -1.7, 2.0, -1.4}) {
    views.push_back(testing::RenderSphereView(k, eye, {0.05, -0.02, 0.1}, 0.35));
  }
  return views;
}

// After each of several integrations, the store assembled from dirty-block updates holds the
// triangles a full extraction of the volume gives, at the same positions.
TEST(BlockMeshStore, AssembledStoreEqualsFullExtraction) {
  const Parallel pool(2);
  const std::vector<testing::SphereView> views = Views();
  for (float voxel : {0.02f, 0.01f}) {
    fusion::TsdfVolume volume({.voxel_m = voxel, .truncation_m = 4 * voxel, .max_depth_m = 3.0f});
    MarchingCubesConfig mc;
    mc.colors = false;
    BlockMeshStore store(mc);
    std::uint64_t last_version = 0;
    for (const testing::SphereView& v : views) {
      const auto dirty = volume.Integrate(
          {.depth = &v.depth, .intrinsics = testing::KinectV2Depth(), .T_world_cam = v.T_world_cam},
          pool);
      // Blocks no update reaches keep their meshes and versions.
      std::vector<std::pair<BlockIndex, std::uint64_t>> before;
      for (const BlockMesh* m : store.Meshes()) before.emplace_back(m->index, m->version);
      const BlockMeshDelta delta = store.Update(volume, dirty, pool);
      EXPECT_FALSE(delta.empty());
      EXPECT_EQ(store.version(), last_version + 1);
      last_version = store.version();
      for (const auto& entry : before) {
        // (No structured binding: clang 14 cannot capture one in the lambda below.)
        const BlockIndex index = entry.first;
        const std::uint64_t version = entry.second;
        const bool reached = std::any_of(dirty.begin(), dirty.end(), [&](const BlockIndex& d) {
          return d.x - index.x >= 0 && d.x - index.x <= 1 && d.y - index.y >= 0 &&
                 d.y - index.y <= 1 && d.z - index.z >= 0 && d.z - index.z <= 1;
        });
        if (reached) continue;
        const BlockMesh* m = store.Find(index);
        ASSERT_NE(m, nullptr);
        EXPECT_EQ(m->version, version);
      }
      for (const BlockIndex& b : delta.added) EXPECT_EQ(store.Find(b)->version, store.version());
      for (const BlockIndex& b : delta.changed) EXPECT_EQ(store.Find(b)->version, store.version());
      for (const BlockIndex& b : delta.removed) EXPECT_EQ(store.Find(b), nullptr);

      const TriangleMesh full = ExtractMesh(volume, pool, {}, mc);
      const TriangleMesh assembled = store.Assemble();
      ASSERT_GT(full.num_triangles(), 1000u);
      ASSERT_EQ(assembled.num_triangles(), full.num_triangles()) << voxel;
      EXPECT_EQ(assembled.normals.size(), assembled.positions.size());
      const std::vector<Corners> a = SortedTriangles(assembled), b = SortedTriangles(full);
      EXPECT_LT(WorstCornerDistance(a, b), 1e-5) << voxel;
    }
  }
}

// A dirty-block update at 2 cm after a frame that moved: the time per update, printed.
TEST(BlockMeshStore, DirtyUpdateTimeAt2cm) {
  const Parallel pool(2);
  const std::vector<testing::SphereView> views = Views();
  fusion::TsdfVolume volume({.voxel_m = 0.02f, .truncation_m = 0.08f, .max_depth_m = 5.0f});
  MarchingCubesConfig mc;
  mc.colors = false;
  BlockMeshStore store(mc);
  double worst_ms = 0, total_ms = 0, full_ms = 0, cpu_ms = 0;
  std::size_t dirty_blocks = 0;
  ExtractScratch scratch;
  TriangleMesh full;
  for (int round = 0; round < 3; ++round) {
    for (const testing::SphereView& v : views) {
      const auto dirty = volume.Integrate(
          {.depth = &v.depth, .intrinsics = testing::KinectV2Depth(), .T_world_cam = v.T_world_cam},
          pool);
      const std::clock_t c0 = std::clock();  // CPU time of the process, all threads
      const auto t0 = std::chrono::steady_clock::now();
      (void)store.Update(volume, dirty, pool);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      const double ms_cpu = 1e3 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
      const auto t1 = std::chrono::steady_clock::now();
      ExtractMesh(volume, pool, {}, mc, scratch, full);
      const double ms_full =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count();
      if (round > 0) {
        worst_ms = std::max(worst_ms, ms);
        total_ms += ms;
        full_ms += ms_full;
        cpu_ms += ms_cpu;
        dirty_blocks += dirty.size();
      }
    }
  }
  const double n = static_cast<double>(2 * views.size());
  std::printf(
      "dirty-block update at 2 cm, %d threads: %.2f ms mean, %.2f ms worst, %.2f ms CPU (%.0f "
      "dirty blocks/frame; full extraction of the %zu blocks %.2f ms)\n",
      pool.threads(), total_ms / n, worst_ms, cpu_ms / n, static_cast<double>(dirty_blocks) / n,
      volume.num_blocks(), full_ms / n);
  EXPECT_GT(store.size(), 100u);
}

}  // namespace
}  // namespace telemesh::meshing
