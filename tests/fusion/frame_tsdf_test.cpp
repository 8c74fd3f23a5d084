#include "telemesh/fusion/frame_tsdf.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <utility>

#include "support/sphere_view.hpp"
#include "telemesh/core/cpu_features.hpp"
#include "telemesh/fusion/band_blocks.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::fusion {
namespace {

using testing::RenderSphereView;
using View = testing::SphereView;
PinholeIntrinsics KinectV2() { return testing::KinectV2Depth(); }
View Render(double eye_z, const Eigen::Vector3d& c_world, double r) {
  return RenderSphereView(KinectV2(), eye_z, c_world, r);
}

const Eigen::Vector3d kCentre(0.05, -0.02, 0.1);
constexpr double kRadius = 0.35;

const std::array<View, 2>& FrontBack() {
  static const std::array<View, 2> views = {Render(-2.0, kCentre, kRadius),
                                            Render(2.0, kCentre, kRadius)};
  return views;
}

std::array<DepthFrameInput, 2> Inputs(bool carve) {
  std::array<DepthFrameInput, 2> in{};
  for (std::size_t c = 0; c < 2; ++c) {
    const View& v = FrontBack()[c];
    in[c] = {.depth = &v.depth,
             .intrinsics = KinectV2(),
             .T_world_cam = v.T_world_cam,
             .mask = &v.mask,
             .carve_masked = carve};
  }
  return in;
}

TsdfConfig Config(float voxel) {
  TsdfConfig cfg;
  cfg.voxel_m = voxel;
  cfg.truncation_m = 4 * voxel;
  cfg.weighting = TsdfWeighting::kDepthNoise;
  return cfg;
}

// The per-frame volume holds the same blocks and voxel values as integrating the cameras one by
// one into a TsdfVolume.
TEST(FrameTsdf, MatchesPerCameraIntegration) {
  const Parallel pool(2);
  for (float voxel : {0.01f, 0.005f}) {
    for (bool carve : {false, true}) {
      TsdfVolume reference(Config(voxel));
      for (const auto& f : Inputs(carve)) (void)reference.Integrate(f, pool);
      FrameTsdf frame(Config(voxel));
      ASSERT_TRUE(frame.Fuse(Inputs(carve), pool).has_value());
      ASSERT_EQ(frame.num_blocks(), reference.num_blocks()) << voxel;
      std::size_t observed = 0, mismatched = 0;
      double worst = 0;
      for (std::size_t i = 0; i < reference.num_blocks(); ++i) {
        const TsdfBlock& rb = reference.block(i);
        const std::int32_t j = frame.Find(rb.index);
        ASSERT_GE(j, 0);
        const FrameTsdfBlock& fb = frame.block(static_cast<std::size_t>(j));
        ASSERT_EQ(fb.index, rb.index);
        for (std::size_t v = 0; v < kBlockVoxels; ++v) {
          const bool seen = rb.weight[v] > 0;
          const bool frame_seen = fb.tsdf[v] <= 1.0f;
          if (seen != frame_seen) {
            ++mismatched;
            continue;
          }
          if (!seen) continue;
          ++observed;
          worst = std::max(worst, static_cast<double>(std::abs(fb.tsdf[v] - rb.tsdf[v])));
        }
      }
      EXPECT_GT(observed, 50000u) << voxel;
      EXPECT_EQ(mismatched, 0u) << voxel << " carve " << carve;
      EXPECT_LT(worst, 1e-4) << voxel << " carve " << carve;
    }
  }
}

// Every edge of the mesh is shared by at most two triangles, traversed once each way (watertight
// across blocks, consistently oriented), and the vertices lie on the sphere.
TEST(FrameTsdf, MeshIsManifoldOrientedAndOnTheSphere) {
  const Parallel pool(2);
  for (float voxel : {0.01f, 0.005f}) {
    FrameTsdf frame(Config(voxel));
    ASSERT_TRUE(frame.Fuse(Inputs(true), pool).has_value());
    meshing::ExtractScratch scratch;
    TriangleMesh mesh;
    meshing::ExtractMesh(frame, pool, {}, scratch, mesh);
    ASSERT_GT(mesh.num_triangles(), 5000u);
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
    for (const Triangle& t : mesh.triangles) {
      for (std::size_t k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
    }
    std::size_t repeated = 0, border = 0;
    for (const auto& [e, n] : directed) {
      repeated += n > 1 ? 1 : 0;
      border += directed.count({e.second, e.first}) == 0 ? 1 : 0;
    }
    EXPECT_EQ(repeated, 0u) << voxel;
    // Open edges only along the rim, which the front and back cameras both see at grazing angles.
    EXPECT_LT(static_cast<double>(border), 0.08 * static_cast<double>(directed.size())) << voxel;
    double sum = 0;
    const Eigen::Vector3f c = kCentre.cast<float>();
    for (const auto& p : mesh.positions) sum += std::abs((p - c).norm() - kRadius);
    EXPECT_LT(sum / static_cast<double>(mesh.num_vertices()), 0.25 * voxel) << voxel;
    // The same triangles as marching cubes over the per-camera volume (the fields agree).
    TsdfVolume reference(Config(voxel));
    for (const auto& f : Inputs(true)) (void)reference.Integrate(f, pool);
    meshing::MarchingCubesConfig mc;
    mc.colors = false;
    const TriangleMesh expected = meshing::ExtractMesh(reference, pool, {}, mc);
    EXPECT_NEAR(static_cast<double>(mesh.num_triangles()),
                static_cast<double>(expected.num_triangles()),
                0.002 * static_cast<double>(expected.num_triangles()))
        << voxel;
  }
}

// The AVX2 kernel runs the SSE2 kernel's float operations in the same order (no FMA): the same
// blocks and bit-identical voxels.
TEST(FrameTsdf, Avx2KernelMatchesSse2) {
  if (!CpuHasAvx2()) GTEST_SKIP() << "this CPU has no AVX2: only the SSE2 kernel runs";
  const Parallel pool(2);
  for (float voxel : {0.01f, 0.005f}) {
    for (bool carve : {false, true}) {
      FrameTsdf sse2(Config(voxel)), avx2(Config(voxel));
      sse2.set_kernel(FrameTsdfKernel::kSse2);
      avx2.set_kernel(FrameTsdfKernel::kAvx2);
      ASSERT_EQ(sse2.kernel(), FrameTsdfKernel::kSse2);
      ASSERT_EQ(avx2.kernel(), FrameTsdfKernel::kAvx2);
      ASSERT_TRUE(sse2.Fuse(Inputs(carve), pool).has_value());
      ASSERT_TRUE(avx2.Fuse(Inputs(carve), pool).has_value());
      ASSERT_EQ(avx2.num_blocks(), sse2.num_blocks());
      std::size_t observed = 0, different = 0;
      for (std::size_t i = 0; i < sse2.num_blocks(); ++i) {
        const FrameTsdfBlock& a = sse2.block(i);
        const FrameTsdfBlock& b = avx2.block(i);
        ASSERT_EQ(a.index, b.index);
        for (std::size_t v = 0; v < kBlockVoxels; ++v) {
          observed += a.tsdf[v] <= 1.0f ? 1 : 0;
          different += a.tsdf[v] != b.tsdf[v] ? 1 : 0;
        }
      }
      EXPECT_GT(observed, 50000u) << voxel;
      EXPECT_EQ(different, 0u) << voxel << " carve " << carve;
    }
  }
}

// BandMarcher::March4 (four pixels in SSE2 lanes, as FrameTsdf marches) finds exactly the blocks
// March finds pixel by pixel (as TsdfVolume marches), for groups of 1 to 4 pixels.
TEST(FrameTsdf, FourPixelBandMarchMatchesPerPixel) {
  for (float voxel : {0.01f, 0.005f}) {
    const View& view = FrontBack()[0];
    const DepthFrameInput in = Inputs(true)[0];
    const internal::BandMarcher marcher(in, Config(voxel));
    std::size_t group = 1, marched = 0;
    std::vector<std::uint64_t> one, four;
    internal::RecentKeys recent_one, recent_four;
    for (int v = 0; v < view.depth.height(); ++v) {
      const Eigen::Vector3f row_dir = marcher.RowDir(v);
      std::array<int, 4> us{};
      std::array<float, 4> zs{};
      std::size_t n = 0;
      for (int u = 0; u < view.depth.width(); ++u) {
        const float z = static_cast<float>(view.depth.raw(u, v)) / view.depth.units_per_m;
        if (z <= 0) continue;
        ++marched;
        marcher.March(u, row_dir, z, recent_one, one);
        us[n] = u;
        zs[n++] = z;
        if (n == group) {
          marcher.March4(us.data(), zs.data(), static_cast<int>(n), row_dir, recent_four, four);
          n = 0;
          group = group % 4 + 1;
        }
      }
      if (n > 0)
        marcher.March4(us.data(), zs.data(), static_cast<int>(n), row_dir, recent_four, four);
    }
    for (auto* keys : {&one, &four}) {
      std::sort(keys->begin(), keys->end());
      keys->erase(std::unique(keys->begin(), keys->end()), keys->end());
    }
    EXPECT_GT(marched, 10000u) << voxel;
    EXPECT_GT(one.size(), 100u) << voxel;
    EXPECT_EQ(four, one) << voxel;
  }
}

// BandMarcher::March8 (eight pixels in AVX2 lanes, as both engines march where the CPU has AVX2)
// finds exactly the blocks March finds pixel by pixel, for groups of 1 to 8 pixels, with and
// without depth-adaptive truncation.
TEST(FrameTsdf, EightPixelBandMarchMatchesPerPixel) {
#if TELEMESH_BAND_AVX2
  if (!CpuHasAvx2()) GTEST_SKIP() << "no AVX2";
  for (float sigmas : {0.0f, 4.0f}) {
    for (float voxel : {0.01f, 0.005f}) {
      const View& view = FrontBack()[0];
      const DepthFrameInput in = Inputs(true)[0];
      TsdfConfig config = Config(voxel);
      config.truncation_sigmas = sigmas;
      const internal::BandMarcher marcher(in, config);
      std::size_t group = 1;
      std::vector<std::uint64_t> one, eight;
      internal::RecentKeys recent_one, recent_eight;
      for (int v = 0; v < view.depth.height(); ++v) {
        const Eigen::Vector3f row_dir = marcher.RowDir(v);
        std::array<int, 8> us{};
        std::array<float, 8> zs{};
        std::size_t n = 0;
        for (int u = 0; u < view.depth.width(); ++u) {
          const float z = static_cast<float>(view.depth.raw(u, v)) / view.depth.units_per_m;
          if (z <= 0) continue;
          marcher.March(u, row_dir, z, recent_one, one);
          us[n] = u;
          zs[n++] = z;
          if (n == group) {
            marcher.March8(us.data(), zs.data(), static_cast<int>(n), row_dir, recent_eight, eight);
            n = 0;
            group = group % 8 + 1;
          }
        }
        if (n > 0)
          marcher.March8(us.data(), zs.data(), static_cast<int>(n), row_dir, recent_eight, eight);
      }
      for (auto* keys : {&one, &eight}) {
        std::sort(keys->begin(), keys->end());
        keys->erase(std::unique(keys->begin(), keys->end()), keys->end());
      }
      EXPECT_GT(one.size(), 100u) << voxel;
      EXPECT_EQ(eight, one) << voxel << " sigmas " << sigmas;
    }
  }
#else
  GTEST_SKIP() << "no AVX2 build";
#endif
}

TEST(FrameTsdf, RejectsBadFrameSets) {
  FrameTsdf frame;
  const Parallel pool(1);
  std::vector<DepthFrameInput> many(FrameTsdf::kMaxCameras + 1, Inputs(true)[0]);
  const Status too_many = frame.Fuse(many, pool);
  ASSERT_FALSE(too_many.has_value());
  EXPECT_NE(too_many.error().message.find("65 frames"), std::string::npos);
  std::array<DepthFrameInput, 1> none{};
  const Status no_depth = frame.Fuse(none, pool);
  ASSERT_FALSE(no_depth.has_value());
  EXPECT_NE(no_depth.error().message.find("frame 0"), std::string::npos);
  EXPECT_EQ(frame.num_blocks(), 0u);
  // A mask of another size than its depth image, after a good frame set: nothing stale is left.
  ASSERT_TRUE(frame.Fuse(Inputs(true), pool).has_value());
  ASSERT_GT(frame.num_blocks(), 0u);
  const BlockIndex kept = frame.block(0).index;
  const MaskImage small(16, 16, 1);
  std::array<DepthFrameInput, 1> bad_mask = {Inputs(true)[0]};
  bad_mask[0].mask = &small;
  const Status wrong_size = frame.Fuse(bad_mask, pool);
  ASSERT_FALSE(wrong_size.has_value());
  EXPECT_NE(wrong_size.error().message.find("mask is 16x16"), std::string::npos);
  EXPECT_EQ(frame.num_blocks(), 0u);
  EXPECT_EQ(frame.Find(kept), -1);
}

}  // namespace
}  // namespace telemesh::fusion
