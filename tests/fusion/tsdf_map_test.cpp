// The growing map (TsdfVolume) against a scalar reference of the projective update it replaced
// (array-of-structs voxels, one voxel at a time), and the map's options.
#include <gtest/gtest.h>

#include <unistd.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <unordered_map>
#include <vector>

#include "telemesh/fusion/band_blocks.hpp"
#include "telemesh/fusion/block_swap.hpp"
#include "telemesh/fusion/raycast.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::fusion {
namespace {

PinholeIntrinsics Kinect() { return PinholeIntrinsics::FromFov(320, 240, 62.0, 48.6); }

// A sphere (centre c, radius r) in front of the wall z = wall_z, world frame, seen from
// T_world_cam: depth in mm and a colour that varies over the surface.
struct Scene {
  Eigen::Vector3d c{0.0, 0.0, 1.5};
  double r = 0.3;
  double wall_z = 2.5;
};

struct Frame {
  DepthImage depth;
  ColorImage color;
  Transform3d T_world_cam;
  Image<float> exact_z;               // unrounded depth in metres, 0 where nothing is hit
  Image<Eigen::Vector3f> normal_cam;  // the surface normal in the camera frame
};

Frame Render(const Scene& sc, const PinholeIntrinsics& k, const Transform3d& T_world_cam) {
  Frame f{DepthImage{Image<std::uint16_t>(k.width, k.height, 0), 1000.0f},
          ColorImage(k.width, k.height, Rgb8{}), T_world_cam, Image<float>(k.width, k.height, 0),
          Image<Eigen::Vector3f>(k.width, k.height, Eigen::Vector3f::Zero())};
  const Eigen::Matrix3d& R = T_world_cam.R;
  const Eigen::Vector3d& o = T_world_cam.t;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d ray_cam((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
      const Eigen::Vector3d d = R * ray_cam;  // z_cam = s along d
      double s = -1;
      if (std::abs(d.z()) > 1e-9) s = (sc.wall_z - o.z()) / d.z();
      Eigen::Vector3d p = o + s * d;
      Eigen::Vector3d n(0, 0, -1);
      const Eigen::Vector3d oc = o - sc.c;
      const double a = d.squaredNorm(), b = 2 * d.dot(oc), cc = oc.squaredNorm() - sc.r * sc.r;
      const double disc = b * b - 4 * a * cc;
      if (disc >= 0) {
        const double hit = (-b - std::sqrt(disc)) / (2 * a);
        if (hit > 0 && (s < 0 || hit < s)) {
          s = hit;
          n = (o + s * d - sc.c).normalized();
        }
      }
      if (s <= 0) continue;
      p = o + s * d;
      f.exact_z(u, v) = static_cast<float>(s);
      f.normal_cam(u, v) = (R.transpose() * n).cast<float>();
      f.depth.raw(u, v) = static_cast<std::uint16_t>(std::lround(s * 1000.0));
      f.color(u, v) = {static_cast<std::uint8_t>(128 + 100 * std::sin(20 * p.x())),
                       static_cast<std::uint8_t>(128 + 100 * std::sin(20 * p.y())),
                       static_cast<std::uint8_t>(128 + 100 * std::sin(20 * p.z()))};
    }
  return f;
}

// Poses around the sphere, looking at it from about 1.2-1.6 m.
std::vector<Transform3d> Poses() {
  std::vector<Transform3d> poses;
  for (int i = 0; i < 4; ++i) {
    const double a = -0.3 + 0.2 * i;
    poses.push_back(Transform3d::FromAxisAngle(
        {0.1, 1, 0}, a, {-1.2 * std::sin(a), 0.05 * i, 1.5 - 1.3 * std::cos(a)}));
  }
  return poses;
}

// The voxel update TsdfVolume had before its blocks became structs of arrays, voxel by voxel, on
// blocks allocated by marching each pixel's band (BandMarcher::March).
struct RefVoxel {
  float tsdf = 0, weight = 0;
  Rgb8 color;
};
using RefBlocks = std::unordered_map<std::uint64_t, std::vector<RefVoxel>>;

std::vector<std::uint64_t> RefIntegrate(const DepthFrameInput& frame, const TsdfConfig& config,
                                        RefBlocks& blocks) {
  const DepthImage& depth = *frame.depth;
  const int width = depth.width(), height = depth.height();
  const float to_m = 1.0f / depth.units_per_m;
  const internal::BandMarcher marcher(frame, config);
  std::vector<std::uint64_t> keys;
  internal::RecentKeys recent;
  for (int v = 0; v < height; ++v) {
    const Eigen::Vector3f row_dir = marcher.RowDir(v);
    for (int u = 0; u < width; ++u) {
      const float z = static_cast<float>(depth.raw(u, v)) * to_m;
      if (z < config.min_depth_m || z > config.max_depth_m) continue;
      if (frame.mask && (*frame.mask)(u, v) == 0) continue;
      marcher.March(u, row_dir, z, recent, keys);
    }
  }
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  const PinholeF K = PinholeF::From(frame.intrinsics);
  const Transform3f T_cam_world = frame.T_world_cam.Inverse().cast<float>();
  const float trunc = config.truncation_m;
  for (const std::uint64_t key : keys) {
    std::vector<RefVoxel>& voxels = blocks[key];
    voxels.resize(kBlockVoxels);
    const BlockIndex b = internal::IndexFromKey(key);
    for (int z = 0; z < kBlockSide; ++z)
      for (int y = 0; y < kBlockSide; ++y)
        for (int x = 0; x < kBlockSide; ++x) {
          RefVoxel& voxel = voxels[static_cast<std::size_t>((z * kBlockSide + y) * kBlockSide + x)];
          const Eigen::Vector3f p =
              T_cam_world * (Eigen::Vector3f(static_cast<float>(b.x * kBlockSide + x),
                                             static_cast<float>(b.y * kBlockSide + y),
                                             static_cast<float>(b.z * kBlockSide + z)) *
                             config.voxel_m);
          if (p.z() <= config.min_depth_m) continue;
          const float inv_z = 1.0f / p.z();
          const float fu = K.fx * p.x() * inv_z + K.cx, fv = K.fy * p.y() * inv_z + K.cy;
          if (fu < -0.5f || fv < -0.5f) continue;
          const int u = static_cast<int>(fu + 0.5f), v = static_cast<int>(fv + 0.5f);
          if (u >= width || v >= height) continue;
          const float d = static_cast<float>(depth.raw(u, v)) * to_m;
          if (d < config.min_depth_m || d > config.max_depth_m) continue;
          const float sdf = d - p.z();
          const bool masked = frame.mask && (*frame.mask)(u, v) == 0;
          float tr = trunc;
          if (config.truncation_sigmas > 0) {
            const float dz = d - 0.4f;
            tr = std::max(trunc, config.truncation_sigmas * (0.0012f + 0.0019f * dz * dz));
          }
          if (masked && (!frame.carve_masked || sdf < tr)) continue;
          if (sdf < -tr) continue;
          const float tsdf = std::min(1.0f, sdf / tr);
          const float w =
              config.weighting == TsdfWeighting::kDepthNoise ? internal::DepthNoiseWeight(d) : 1.0f;
          const float w_sum = voxel.weight + w;
          voxel.tsdf = (voxel.tsdf * voxel.weight + tsdf * w) / w_sum;
          if (frame.color) {
            const Rgb8 c = (*frame.color)(u, v);
            const float a = w / w_sum;
            auto mix = [a](std::uint8_t old, std::uint8_t now) {
              return static_cast<std::uint8_t>(
                  static_cast<float>(old) +
                  a * (static_cast<float>(now) - static_cast<float>(old)) + 0.5f);
            };
            voxel.color = {mix(voxel.color.r, c.r), mix(voxel.color.g, c.g),
                           mix(voxel.color.b, c.b)};
          }
          voxel.weight = std::min(w_sum, config.max_weight);
        }
  }
  return keys;
}

// Voxels observed by both, voxels that differ (observed by one only, or tsdf or relative weight
// more than 1e-4 and 1e-5 apart: a voxel position differs by float rounding, a few 1e-7 m,
// which is up to 1e-5 of a 4 cm truncation per frame), colours more than a level apart, and the
// mean |tsdf difference|.
struct Difference {
  std::size_t observed = 0, differ = 0, colour_off = 0;
  double mean_tsdf = 0;
};

Difference Compare(const TsdfVolume& volume, const RefBlocks& ref) {
  Difference d;
  for (const auto& [key, voxels] : ref) {
    const TsdfBlock* b = volume.Find(internal::IndexFromKey(key));
    if (b == nullptr) {
      d.differ += kBlockVoxels;
      continue;
    }
    const std::int64_t id = volume.FindId(b->index);
    const TsdfColorBlock* colors = volume.color(static_cast<std::size_t>(id));
    for (std::size_t v = 0; v < kBlockVoxels; ++v) {
      const RefVoxel& r = voxels[v];
      if ((r.weight > 0) != (b->weight[v] > 0)) {
        ++d.differ;
        continue;
      }
      if (r.weight == 0) continue;
      ++d.observed;
      const double dt = std::abs(r.tsdf - b->tsdf[v]);
      d.mean_tsdf += dt;
      d.differ += dt > 1e-4 || std::abs(r.weight - b->weight[v]) > 1e-5 * r.weight;
      if (colors != nullptr) {
        const Rgb8 c = (*colors)[v];
        d.colour_off += std::abs(c.r - r.color.r) > 1 || std::abs(c.g - r.color.g) > 1 ||
                        std::abs(c.b - r.color.b) > 1;
      }
    }
  }
  d.mean_tsdf /= static_cast<double>(std::max<std::size_t>(1, d.observed));
  return d;
}

// Several frames from moving poses, with and without colour, noise weighting, a carving mask and
// depth-adaptive truncation: the same blocks, and the same voxel values within float rounding.
// (The reference differs from the old update only in transforming each voxel centre.)
TEST(TsdfMap, MatchesTheScalarReference) {
  const PinholeIntrinsics k = Kinect();
  const Scene scene;
  std::vector<Frame> frames;
  for (const Transform3d& T : Poses()) frames.push_back(Render(scene, k, T));
  // The mask keeps the left three quarters of each image.
  MaskImage mask(k.width, k.height, 0);
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < 3 * k.width / 4; ++u) mask(u, v) = 1;
  for (int variant = 0; variant < 4; ++variant) {
    TsdfConfig config{.voxel_m = 0.01f, .truncation_m = 0.04f, .max_weight = 3.0f};
    if (variant == 1) config.weighting = TsdfWeighting::kDepthNoise;
    if (variant == 3) config.truncation_sigmas = 6.0f;
    const bool colour = variant != 1, masked = variant == 2;
    TsdfVolume volume(config);
    RefBlocks ref;
    for (const Frame& f : frames) {
      const DepthFrameInput in{.depth = &f.depth,
                               .color = colour ? &f.color : nullptr,
                               .intrinsics = k,
                               .T_world_cam = f.T_world_cam,
                               .mask = masked ? &mask : nullptr,
                               .carve_masked = masked};
      const std::vector<BlockIndex> touched = volume.Integrate(in, Parallel(2));
      const std::vector<std::uint64_t> ref_keys = RefIntegrate(in, config, ref);
      ASSERT_EQ(touched.size(), ref_keys.size()) << "variant " << variant;
      for (std::size_t i = 0; i < touched.size(); ++i) {
        ASSERT_EQ(BlockKey(touched[i]), ref_keys[i]) << "variant " << variant;
      }
    }
    EXPECT_EQ(volume.num_blocks(), ref.size());
    EXPECT_EQ(volume.has_color(), colour);
    const Difference d = Compare(volume, ref);
    EXPECT_GT(d.observed, 100000u) << "variant " << variant;
    // The kernel forms voxel positions as row start + x * step (the reference transforms each
    // centre): a voxel whose projection lies within rounding of a pixel border may take the
    // neighbouring pixel. That is all that may differ.
    EXPECT_LT(static_cast<double>(d.differ), 2e-4 * static_cast<double>(d.observed))
        << "variant " << variant << ": " << d.differ << " of " << d.observed;
    EXPECT_LT(d.mean_tsdf, 1e-5) << "variant " << variant;
    // The colour average rounds to bytes each frame: within one level of the reference, except
    // where float rounding tipped a half level.
    EXPECT_LT(static_cast<double>(d.colour_off), 1e-3 * static_cast<double>(d.observed))
        << "variant " << variant;
  }
}

// Depth-adaptive truncation widens the band where sigma_z(z) is large, so more blocks are
// touched, and the surface stays where it is.
TEST(TsdfMap, AdaptiveTruncationWidensTheFarBand) {
  const PinholeIntrinsics k = Kinect();
  Scene scene;
  scene.wall_z = 4.2;
  const Frame f = Render(scene, k, Transform3d::Identity());
  const DepthFrameInput in{.depth = &f.depth, .intrinsics = k, .T_world_cam = f.T_world_cam};
  TsdfVolume fixed({.voxel_m = 0.01f, .truncation_m = 0.03f});
  TsdfVolume adaptive({.voxel_m = 0.01f, .truncation_m = 0.03f, .truncation_sigmas = 3.0f});
  const auto a = fixed.Integrate(in, Parallel(2));
  const auto b = adaptive.Integrate(in, Parallel(2));
  EXPECT_GT(b.size(), a.size() * 5 / 4);
  meshing::MarchingCubesConfig mc;
  mc.colors = false;
  for (const TsdfVolume* v : {&fixed, &adaptive}) {
    const TriangleMesh m = meshing::ExtractMesh(*v, Parallel(2), {}, mc);
    ASSERT_GT(m.num_triangles(), 1000u);
    std::size_t near = 0, on_surface = 0;
    for (const Eigen::Vector3f& p : m.positions) {
      const double e_sphere = std::abs((p.cast<double>() - scene.c).norm() - scene.r);
      const double e_wall = std::abs(p.z() - scene.wall_z);
      on_surface += std::min(e_sphere, e_wall) < 0.005;
      ++near;
    }
    EXPECT_GT(static_cast<double>(on_surface), 0.97 * static_cast<double>(near));
  }
}

// Raycasting the fused scene from a pose between the integrated ones: hit depths within a quarter
// voxel of the exact surface, normals along the exact ones, colour where the map has it.
TEST(TsdfMap, RaycastHitsTheAnalyticSurface) {
  const PinholeIntrinsics k = Kinect();
  const Scene scene;
  constexpr float kVoxel = 0.01f;
  TsdfVolume volume({.voxel_m = kVoxel, .truncation_m = 4 * kVoxel});
  for (const Transform3d& T : Poses()) {
    const Frame f = Render(scene, k, T);
    (void)volume.Integrate(
        {.depth = &f.depth, .color = &f.color, .intrinsics = k, .T_world_cam = T}, Parallel(2));
  }
  const Transform3d T_world_cam = Transform3d::FromAxisAngle({0.1, 1, 0}, -0.05, {0.1, 0.08, 0.2});
  const Frame truth = Render(scene, k, T_world_cam);
  RaycastImages out;
  Raycast(volume, k, T_world_cam, Parallel(2), out);
  ASSERT_EQ(out.points.width(), k.width);
  ASSERT_EQ(out.color.width(), k.width);
  std::vector<double> errors;
  std::size_t surface = 0, hits = 0, normals_close = 0, normals = 0, spurious = 0, coloured = 0;
  for (int v = 1; v + 1 < k.height; ++v)
    for (int u = 1; u + 1 < k.width; ++u) {
      const float z = truth.exact_z(u, v);
      const Eigen::Vector3f& p = out.points(u, v);
      if (z == 0) {
        spurious += !std::isnan(p.z());
        continue;
      }
      // Away from depth edges, where the nearest-pixel tsdf is not the surface's.
      bool edge = false;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du)
          edge |= std::abs(truth.exact_z(u + du, v + dv) - z) > 0.02f;
      if (edge) continue;
      ++surface;
      if (std::isnan(p.z())) continue;
      ++hits;
      errors.push_back(std::abs(p.z() - z));
      // The hit lies on its pixel's ray.
      EXPECT_NEAR(p.x() / p.z(), (u - k.cx) / k.fx, 1e-4);
      const Eigen::Vector3f& n = out.normals(u, v);
      if (!std::isnan(n.x())) {
        ++normals;
        normals_close += n.dot(truth.normal_cam(u, v)) > std::cos(10.0 * M_PI / 180.0);
      }
      const Rgb8 c = out.color(u, v);
      coloured += c.r != 0 || c.g != 0 || c.b != 0;
    }
  ASSERT_GT(surface, 30000u);
  EXPECT_GT(static_cast<double>(hits), 0.98 * static_cast<double>(surface));
  EXPECT_EQ(spurious, 0u);
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2];
  const double p99 = errors[errors.size() * 99 / 100];
  EXPECT_LT(median, kVoxel / 10) << "p99 " << p99;
  EXPECT_LT(p99, kVoxel / 4) << "median " << median;
  EXPECT_GT(static_cast<double>(normals_close), 0.95 * static_cast<double>(normals));
  EXPECT_GT(static_cast<double>(coloured), 0.98 * static_cast<double>(hits));
}

// Blocks swept out of memory by distance and loaded back come back bit-identical, and the blocks
// that stayed are untouched by the removals around them.
TEST(TsdfMap, SweptOutBlocksReloadBitIdentical) {
  const PinholeIntrinsics k = Kinect();
  const Scene scene;
  TsdfVolume volume({.voxel_m = 0.01f, .truncation_m = 0.04f});
  for (const Transform3d& T : Poses()) {
    const Frame f = Render(scene, k, T);
    (void)volume.Integrate(
        {.depth = &f.depth, .color = &f.color, .intrinsics = k, .T_world_cam = T}, Parallel(2));
  }
  struct Copy {
    TsdfBlock block;
    TsdfColorBlock color;
  };
  std::unordered_map<std::uint64_t, Copy> snapshot;
  for (std::size_t i = 0; i < volume.num_blocks(); ++i) {
    snapshot[BlockKey(volume.block(i).index)] = {volume.block(i), *volume.color(i)};
  }
  const auto same = [&](const TsdfVolume& v, std::size_t i) {
    const Copy& c = snapshot.at(BlockKey(v.block(i).index));
    return std::memcmp(c.block.tsdf.data(), v.block(i).tsdf.data(), sizeof(c.block.tsdf)) == 0 &&
           std::memcmp(c.block.weight.data(), v.block(i).weight.data(), sizeof(c.block.weight)) ==
               0 &&
           std::memcmp(c.color.data(), v.color(i)->data(), sizeof(c.color)) == 0;
  };
  const std::size_t all = volume.num_blocks();
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("telemesh-swap-test-" + std::to_string(getpid()) + ".pack");
  auto swap = BlockSwap::Create(path);
  ASSERT_TRUE(swap.has_value()) << swap.error().message;
  // The sphere stays (within 1.2 m of the origin camera), the wall goes.
  const Eigen::Vector3f centre(0, 0, 1.2f);
  const auto out = swap->SwapOut(volume, centre, 0.6f);
  ASSERT_TRUE(out.has_value()) << out.error().message;
  EXPECT_GT(*out, all / 3);
  EXPECT_EQ(volume.num_blocks() + *out, all);
  EXPECT_EQ(swap->stored_blocks(), *out);
  // Compressed to well under the blocks' bytes in memory.
  EXPECT_LT(swap->file_bytes(), *out * (sizeof(TsdfBlock) + sizeof(TsdfColorBlock)) / 2);
  for (std::size_t i = 0; i < volume.num_blocks(); ++i) ASSERT_TRUE(same(volume, i));
  // Back in, bit-identical.
  const auto in = swap->SwapIn(volume, centre, 100.0f);
  ASSERT_TRUE(in.has_value()) << in.error().message;
  EXPECT_EQ(*in, *out);
  EXPECT_EQ(volume.num_blocks(), all);
  EXPECT_EQ(swap->stored_blocks(), 0u);
  std::size_t identical = 0;
  for (std::size_t i = 0; i < volume.num_blocks(); ++i) identical += same(volume, i);
  EXPECT_EQ(identical, all);
  // Bytes that are not what was written are an error naming the file, not a block.
  ASSERT_TRUE(swap->SwapOut(volume, centre, 0.6f).has_value());
  {
    std::FILE* f = std::fopen(path.c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::vector<std::uint8_t> junk(static_cast<std::size_t>(swap->file_bytes()), 0x5A);
    std::fwrite(junk.data(), 1, junk.size(), f);
    std::fclose(f);
  }
  const auto bad = swap->SwapIn(volume, centre, 100.0f);
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(bad.error().message.find(path.string()), std::string::npos) << bad.error().message;
  std::filesystem::remove(path);
}

// The block table survives growth past many rehashes and Clear().
TEST(TsdfMap, BlockTableGrowsAndClears) {
  TsdfVolume volume;
  std::vector<BlockIndex> all;
  for (int i = 0; i < 5000; ++i) all.push_back({i % 17 - 8, (i / 17) % 19 - 9, i / (17 * 19) - 7});
  for (const BlockIndex& b : all) volume.Allocate(b).tsdf[3] = static_cast<float>(b.x);
  ASSERT_EQ(volume.num_blocks(), all.size());
  for (const BlockIndex& b : all) {
    const TsdfBlock* found = volume.Find(b);
    ASSERT_NE(found, nullptr);
    EXPECT_EQ(found->index, b);
    EXPECT_EQ(found->tsdf[3], static_cast<float>(b.x));
  }
  EXPECT_EQ(volume.Find({100, 100, 100}), nullptr);
  volume.Clear();
  EXPECT_EQ(volume.num_blocks(), 0u);
  EXPECT_EQ(volume.Find(all[7]), nullptr);
  const TsdfBlock& again = volume.Allocate(all[7]);
  EXPECT_EQ(again.tsdf[3], 0.0f);  // a reused block starts unobserved
  EXPECT_EQ(again.weight[3], 0.0f);
  // Removal keeps every other block findable (backward-shift deletion in the table).
  for (const BlockIndex& b : all) volume.Allocate(b).tsdf[3] = static_cast<float>(b.y);
  for (std::size_t i = 0; i < all.size(); i += 2) EXPECT_TRUE(volume.Remove(all[i]));
  EXPECT_FALSE(volume.Remove(all[0]));
  EXPECT_EQ(volume.num_blocks(), all.size() / 2);
  for (std::size_t i = 0; i < all.size(); ++i) {
    const TsdfBlock* found = volume.Find(all[i]);
    if (i % 2 == 0) {
      EXPECT_EQ(found, nullptr);
    } else {
      ASSERT_NE(found, nullptr);
      EXPECT_EQ(found->tsdf[3], static_cast<float>(all[i].y));
    }
  }
}

}  // namespace
}  // namespace telemesh::fusion
