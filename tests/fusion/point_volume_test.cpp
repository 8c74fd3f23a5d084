#include "telemesh/fusion/point_volume.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "support/sphere_view.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::fusion {
namespace {

// Points on a sphere with outward normals, about `spacing` apart (a Fibonacci lattice).
void SampleSphere(float radius, float spacing, const Eigen::Vector3f& centre,
                  std::vector<Eigen::Vector3f>& points, std::vector<Eigen::Vector3f>& normals) {
  const auto n = static_cast<int>(4 * std::numbers::pi * radius * radius / (spacing * spacing));
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / n;
    const double r = std::sqrt(1.0 - z * z);
    const Eigen::Vector3f d(static_cast<float>(r * std::cos(golden * i)),
                            static_cast<float>(r * std::sin(golden * i)), static_cast<float>(z));
    points.push_back(centre + radius * d);
    normals.push_back(d);
  }
}

struct RadialError {
  double mean_abs = 0;
  double max_abs = 0;
};

RadialError Radial(const TriangleMesh& mesh, const Eigen::Vector3f& centre, float radius) {
  RadialError e;
  for (const auto& p : mesh.positions) {
    const double d = std::abs((p - centre).norm() - radius);
    e.mean_abs += d;
    e.max_abs = std::max(e.max_abs, d);
  }
  e.mean_abs /= static_cast<double>(std::max<std::size_t>(1, mesh.positions.size()));
  return e;
}

const Eigen::Vector3f kCentre(0.13f, -0.41f, 1.7f);
constexpr float kRadius = 0.25f;

TEST(OccupancyVolume, MeshesTheSampledSurfaceWithinAboutAVoxel) {
  std::vector<Eigen::Vector3f> points, normals;
  SampleSphere(kRadius, 0.004f, kCentre, points, normals);
  Parallel pool(2);
  for (float voxel : {0.01f, 0.005f}) {
    TsdfVolume volume({.voxel_m = voxel, .truncation_m = 4 * voxel});
    PointVolumeScratch scratch;
    auto blocks = BuildOccupancyVolume(points, {}, volume, scratch, Parallel(2));
    ASSERT_TRUE(blocks.has_value()) << blocks.error().message;
    EXPECT_EQ(blocks->size(), volume.num_blocks());
    const TriangleMesh mesh = meshing::ExtractMesh(volume, pool, *blocks, {.colors = false});
    ASSERT_GT(mesh.num_triangles(), 1000u);
    const RadialError e = Radial(mesh, kCentre, kRadius);
    EXPECT_LT(e.max_abs, 1.7 * voxel) << "voxel " << voxel;
    EXPECT_LT(e.mean_abs, 1.1 * voxel)
        << "voxel " << voxel;  // both sheets of the shell sit about a voxel off
  }
}

TEST(OccupancyVolume, SmoothingRemovesTheStaircase) {
  std::vector<Eigen::Vector3f> points, normals;
  SampleSphere(kRadius, 0.003f, kCentre, points, normals);
  Parallel pool(2);
  // Area relative to the thin shell the occupancy encloses: a staircase surface has far more area
  // than the smooth one (the L1 vs L2 length of a diagonal).
  double area[2];
  for (int passes : {0, 2}) {
    TsdfVolume volume({.voxel_m = 0.01f, .truncation_m = 0.04f});
    PointVolumeScratch scratch;
    auto blocks = BuildOccupancyVolume(points, {.smoothing_passes = passes, .iso = 0.2f}, volume,
                                       scratch, pool);
    ASSERT_TRUE(blocks.has_value());
    area[passes ? 1 : 0] = meshing::ExtractMesh(volume, pool, *blocks, {.colors = false}).Area();
  }
  const double sphere = 4 * std::numbers::pi * kRadius * kRadius;
  // Two sheets (outside and inside of the shell) in both cases; raw occupancy adds about 9 % (the
  // asymptotic decider joins diagonal voxels, which cuts the staircase's corners somewhat).
  EXPECT_NEAR(area[1] / (2 * sphere), 1.0, 0.1);
  EXPECT_GT(area[0], area[1] * 1.05);
}

// One blur pass is staged block-sparse (a scatter of the [1 2 1]^3 / 64 kernel per occupied
// voxel): every voxel of every block must hold exactly iso minus that blur of the 0/1 occupancy,
// computed here by brute force, and the blocks must be exactly those the blur reaches. Twice with
// the same scratch and different points: the staging starts from zero every call.
TEST(OccupancyVolume, OnePassIsTheExactBinomialBlurInSparseBlocks) {
  PointVolumeScratch scratch;
  for (int call = 0; call < 2; ++call) {
    std::vector<Eigen::Vector3f> points, normals;
    const Eigen::Vector3f centre =
        kCentre + Eigen::Vector3f(0.037f * static_cast<float>(call), 0, 0);
    SampleSphere(kRadius * (call == 0 ? 1.0f : 0.6f), 0.004f, centre, points, normals);
    std::mt19937 rng(7 + static_cast<unsigned>(call));
    std::uniform_real_distribution<float> u(-0.4f, 0.4f);
    for (int i = 0; i < 50; ++i) points.push_back(centre + Eigen::Vector3f(u(rng), u(rng), u(rng)));
    const float voxel = 0.01f, iso = 0.4f;
    TsdfVolume volume({.voxel_m = voxel, .truncation_m = 4 * voxel});
    auto blocks = BuildOccupancyVolume(points, {.smoothing_passes = 1, .iso = iso}, volume, scratch,
                                       Parallel(2));
    ASSERT_TRUE(blocks.has_value()) << blocks.error().message;
    // The reference: occupied voxels, then the separable kernel summed over their neighbours.
    std::map<std::array<int, 3>, float> field;
    std::map<std::array<int, 3>, bool> occupied;
    const float inv = 1.0f / voxel;  // as the volume quantizes
    for (const Eigen::Vector3f& p : points) {
      occupied[{static_cast<int>(std::floor(p.x() * inv + 0.5f)),
                static_cast<int>(std::floor(p.y() * inv + 0.5f)),
                static_cast<int>(std::floor(p.z() * inv + 0.5f))}] = true;
    }
    const float kernel[3] = {0.25f, 0.5f, 0.25f};
    for (const auto& [v, unused] : occupied) {
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx)
            field[{v[0] + dx, v[1] + dy, v[2] + dz}] +=
                kernel[dx + 1] * kernel[dy + 1] * kernel[dz + 1];
    }
    const auto block_of = [](int v) { return v >= 0 ? v / kBlockSide : -((-v + 7) / kBlockSide); };
    std::vector<BlockIndex> want;
    for (const auto& [v, f] : field)
      want.push_back({block_of(v[0]), block_of(v[1]), block_of(v[2])});
    std::sort(want.begin(), want.end());
    want.erase(std::unique(want.begin(), want.end()), want.end());
    ASSERT_EQ(*blocks, want);
    ASSERT_EQ(volume.num_blocks(), want.size());
    std::size_t mismatched = 0, inside = 0;
    for (const BlockIndex& b : want) {
      const TsdfBlock* block = volume.Find(b);
      ASSERT_NE(block, nullptr);
      for (int z = 0; z < kBlockSide; ++z)
        for (int y = 0; y < kBlockSide; ++y)
          for (int x = 0; x < kBlockSide; ++x) {
            const auto it =
                field.find({b.x * kBlockSide + x, b.y * kBlockSide + y, b.z * kBlockSide + z});
            const float f = it == field.end() ? 0.0f : it->second;
            const auto v = static_cast<std::size_t>((z * kBlockSide + y) * kBlockSide + x);
            mismatched +=
                block->tsdf[v] != std::clamp(iso - f, -1.0f, 1.0f) || block->weight[v] != 1.0f;
            inside += block->tsdf[v] < 0;
          }
    }
    EXPECT_EQ(mismatched, 0u) << "call " << call;
    EXPECT_GT(inside, 1000u);  // the shell is there: the comparison is not of empty blocks
  }
}

TEST(HoppeVolume, SignedDistanceToTangentPlanesIsSubVoxelAccurate) {
  std::vector<Eigen::Vector3f> points, normals;
  SampleSphere(kRadius, 0.004f, kCentre, points, normals);
  Parallel pool(2);
  for (float voxel : {0.01f, 0.005f}) {
    TsdfVolume volume({.voxel_m = voxel, .truncation_m = 3 * voxel});
    PointVolumeScratch scratch;
    auto blocks = BuildHoppeVolume(points, normals, {}, volume, scratch);
    ASSERT_TRUE(blocks.has_value()) << blocks.error().message;
    const TriangleMesh mesh = meshing::ExtractMesh(volume, pool, *blocks, {.colors = false});
    const RadialError e = Radial(mesh, kCentre, kRadius);
    EXPECT_LT(e.mean_abs, 0.1 * voxel) << "voxel " << voxel;
    EXPECT_LT(e.max_abs, 0.5 * voxel) << "voxel " << voxel;
    // One sheet, closed: its area is the sphere's.
    EXPECT_NEAR(mesh.Area() / (4 * std::numbers::pi * kRadius * kRadius), 1.0, 0.03);
  }
}

TEST(HoppeVolume, NoSurfaceBeyondTheSampledPatch) {
  // A flat square patch: the mesh must not extend more than a voxel past its edges.
  std::vector<Eigen::Vector3f> points, normals;
  for (int i = 0; i <= 100; ++i) {
    for (int j = 0; j <= 100; ++j) {
      points.push_back({0.003f * static_cast<float>(i), 0.003f * static_cast<float>(j), 1.0f});
      normals.push_back({0, 0, -1});
    }
  }
  Parallel pool(1);
  TsdfVolume volume({.voxel_m = 0.01f, .truncation_m = 0.03f});
  PointVolumeScratch scratch;
  auto blocks = BuildHoppeVolume(points, normals, {}, volume, scratch);
  ASSERT_TRUE(blocks.has_value());
  const TriangleMesh mesh = meshing::ExtractMesh(volume, pool, *blocks, {.colors = false});
  ASSERT_GT(mesh.num_triangles(), 100u);
  const Aabb box = mesh.Bounds();
  EXPECT_GT(box.min.x(), -0.011f);
  EXPECT_LT(box.max.x(), 0.311f);
  EXPECT_NEAR(box.min.z(), 1.0f, 1e-3f);
  EXPECT_NEAR(box.max.z(), 1.0f, 1e-3f);
  EXPECT_NEAR(mesh.Area(), 0.09, 0.02);
}

// The pixels of a view as world points, computed independently of the volume's folded form.
void ViewPoints(const testing::SphereView& v, const PinholeIntrinsics& k,
                std::vector<Eigen::Vector3f>& points) {
  const PinholeF kf = PinholeF::From(k);
  const Transform3f T = v.T_world_cam.cast<float>();
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      if (v.depth.raw(x, y) == 0 || v.mask(x, y) == 0) continue;
      const float z = static_cast<float>(v.depth.raw(x, y)) / v.depth.units_per_m;
      points.push_back(T.R * kf.Unproject(static_cast<float>(x), static_cast<float>(y), z) + T.t);
    }
}

// Voxels whose tsdf differs between two volumes, and voxels inside either (tsdf < 0).
std::pair<std::size_t, std::size_t> CompareVolumes(const TsdfVolume& a, const TsdfVolume& b) {
  std::size_t differ = 0, inside = 0;
  const TsdfBlock empty{};
  std::vector<BlockIndex> all;
  for (std::size_t i = 0; i < a.num_blocks(); ++i) all.push_back(a.block(i).index);
  for (std::size_t i = 0; i < b.num_blocks(); ++i) all.push_back(b.block(i).index);
  std::sort(all.begin(), all.end());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  for (const BlockIndex& index : all) {
    const TsdfBlock* ba = a.Find(index);
    const TsdfBlock* bb = b.Find(index);
    for (int v = 0; v < kBlockVoxels; ++v) {
      const auto at = static_cast<std::size_t>(v);
      const float ta = ba ? ba->tsdf[at] : empty.tsdf[at];
      const float tb = bb ? bb->tsdf[at] : empty.tsdf[at];
      // A block one volume lacks reads as all "outside" (iso - 0 > 0) in the other's terms.
      differ += (ba != nullptr) == (bb != nullptr) ? ta != tb : (ba ? ta : tb) < 0.4f;
      inside += (ba && ta < 0) || (bb && tb < 0);
    }
  }
  return {differ, inside};
}

TEST(OccupancyVolume, FromDepthViewsIsThePointsVolume) {
  const PinholeIntrinsics k = testing::KinectV2Depth();
  const Eigen::Vector3d centre(0.05, -0.02, 0.1);
  // Millimetre depth from a camera at a whole number of centimetres would put many points exactly
  // on 1 cm voxel borders, where either side is right: the cameras sit off the grid.
  const testing::SphereView front = testing::RenderSphereView(k, -1.20037, centre, 0.3);
  const testing::SphereView back = testing::RenderSphereView(k, 1.30071, centre, 0.3);
  std::vector<Eigen::Vector3f> points;
  ViewPoints(front, k, points);
  ViewPoints(back, k, points);
  ASSERT_GT(points.size(), 20000u);
  const std::vector<OccupancyView> views = {
      {.depth = &front.depth,
       .mask = &front.mask,
       .intrinsics = k,
       .T_world_cam = front.T_world_cam},
      {.depth = &back.depth, .mask = &back.mask, .intrinsics = k, .T_world_cam = back.T_world_cam}};
  const Parallel pool(2);
  PointVolumeScratch scratch_points, scratch_views;
  for (float voxel : {0.01f, 0.005f}) {
    // A crop box that cuts the sphere at x = 0.15: about a third of it is left out.
    const CropBox crop{{-1, -1, -1}, {0.15f, 1, 1}};
    TsdfVolume from_points({.voxel_m = voxel, .truncation_m = 4 * voxel});
    TsdfVolume from_views({.voxel_m = voxel, .truncation_m = 4 * voxel});
    for (int call = 0; call < 2; ++call) {  // the second call reuses the scratch
      auto a = BuildOccupancyVolume(points, {}, from_points, scratch_points, pool, &crop);
      auto b = BuildOccupancyVolume(std::span<const OccupancyView>(views), {}, from_views,
                                    scratch_views, pool, &crop);
      ASSERT_TRUE(a.has_value() && b.has_value());
      EXPECT_EQ(scratch_points.points_used, scratch_views.points_used);
      EXPECT_LT(scratch_points.points_used, points.size() * 9 / 10);
      EXPECT_GT(scratch_points.points_used, points.size() / 2);
      const auto [differ, inside] = CompareVolumes(from_points, from_views);
      EXPECT_GT(inside, voxel < 0.008f ? 12000u : 3000u);
      // Only voxels a rounding away from a point may differ.
      EXPECT_LE(differ, inside / 1000) << "voxel " << voxel << ": " << differ << " of " << inside;
      // Nothing beyond the crop box but the blur's reach.
      for (std::size_t i = 0; i < from_views.num_blocks(); ++i) {
        const TsdfBlock& block = from_views.block(i);
        for (int v = 0; v < kBlockVoxels; ++v) {
          if (block.tsdf[static_cast<std::size_t>(v)] >= 0.4f) continue;
          const float x = static_cast<float>(block.index.x * kBlockSide + v % kBlockSide) * voxel;
          ASSERT_LE(x, crop.hi.x() + 2 * voxel);
        }
      }
    }
  }
  // A pixel box keeps the pixels inside it only; a mask of another size is refused.
  std::vector<OccupancyView> half = views;
  half[0].x1 = k.width / 2;
  half[0].y1 = k.height;
  half[1].x1 = 1;  // one column: nothing of the back view
  half[1].y1 = 1;
  TsdfVolume volume({.voxel_m = 0.01f, .truncation_m = 0.04f});
  const CropBox all{{-1, -1, -1.5f}, {1, 1, 1.5f}};
  ASSERT_TRUE(BuildOccupancyVolume(std::span<const OccupancyView>(half), {}, volume, scratch_views,
                                   pool, &all)
                  .has_value());
  std::size_t left = 0;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width / 2; ++x)
      left += front.depth.raw(x, y) != 0 && front.mask(x, y) != 0;
  EXPECT_EQ(scratch_views.points_used, left);
  const MaskImage small(10, 10, 1);
  half[0].mask = &small;
  auto bad = BuildOccupancyVolume(std::span<const OccupancyView>(half), {}, volume, scratch_views,
                                  pool, &all);
  ASSERT_FALSE(bad.has_value());
  EXPECT_NE(bad.error().message.find("view 0: mask is 10x10, depth 512x424"), std::string::npos)
      << bad.error().message;
}

// The occupancy in a FrameTsdf (the capture pipeline's per-frame layout) meshes as in a
// TsdfVolume: the same vertices and triangles.
TEST(OccupancyVolume, InAFrameTsdfMeshesAsInATsdfVolume) {
  const PinholeIntrinsics k = testing::KinectV2Depth();
  const testing::SphereView front =
      testing::RenderSphereView(k, -1.20037, Eigen::Vector3d(0.05, -0.02, 0.1), 0.3);
  const OccupancyView view{.depth = &front.depth,
                           .mask = &front.mask,
                           .intrinsics = k,
                           .T_world_cam = front.T_world_cam};
  const CropBox crop{{-1, -1, -1.5f}, {1, 1, 1.5f}};
  const Parallel pool(2);
  PointVolumeScratch scratch;
  const TsdfConfig config{.voxel_m = 0.01f, .truncation_m = 0.04f};
  TsdfVolume volume(config);
  FrameTsdf frame(config);
  auto a = BuildOccupancyVolume(std::span<const OccupancyView>(&view, 1), {}, volume, scratch, pool,
                                &crop);
  const std::size_t used = scratch.points_used;
  auto b = BuildOccupancyVolume(std::span<const OccupancyView>(&view, 1), {}, frame, scratch, pool,
                                crop);
  ASSERT_TRUE(a.has_value() && b.has_value());
  EXPECT_EQ(*a, *b);
  EXPECT_EQ(scratch.points_used, used);
  EXPECT_EQ(frame.num_blocks(), volume.num_blocks());
  meshing::MarchingCubesConfig mc;
  mc.colors = false;
  const TriangleMesh from_volume = meshing::ExtractMesh(volume, pool, {}, mc);
  TriangleMesh from_frame;
  meshing::ExtractScratch extract;
  meshing::ExtractMesh(frame, pool, mc, extract, from_frame);
  ASSERT_GT(from_volume.num_triangles(), 2000u);
  EXPECT_EQ(from_frame.num_triangles(), from_volume.num_triangles());
  const auto sorted = [](std::vector<Eigen::Vector3f> p) {
    std::sort(p.begin(), p.end(), [](const Eigen::Vector3f& u, const Eigen::Vector3f& v) {
      return std::lexicographical_compare(u.data(), u.data() + 3, v.data(), v.data() + 3);
    });
    return p;
  };
  EXPECT_EQ(sorted(from_frame.positions), sorted(from_volume.positions));
  // More blur passes are refused for this layout.
  EXPECT_FALSE(BuildOccupancyVolume(std::span<const OccupancyView>(&view, 1),
                                    {.smoothing_passes = 2}, frame, scratch, pool, crop)
                   .has_value());
}

TEST(PointVolumes, RefuseHugeBoxesAndMismatchedNormals) {
  std::vector<Eigen::Vector3f> points = {{0, 0, 0}, {100, 100, 0}};
  TsdfVolume volume({.voxel_m = 0.005f, .truncation_m = 0.02f});
  PointVolumeScratch scratch;
  auto occ = BuildOccupancyVolume(points, {}, volume, scratch, Parallel(2));
  ASSERT_FALSE(occ.has_value());
  EXPECT_NE(occ.error().message.find("voxels allowed"), std::string::npos) << occ.error().message;
  std::vector<Eigen::Vector3f> normals = {{0, 0, 1}};
  auto hop = BuildHoppeVolume(points, normals, {}, volume, scratch);
  ASSERT_FALSE(hop.has_value());
  EXPECT_NE(hop.error().message.find("1 normals for 2 points"), std::string::npos);
  points[1].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(BuildOccupancyVolume(points, {}, volume, scratch, Parallel(2)).has_value());
}

}  // namespace
}  // namespace telemesh::fusion
