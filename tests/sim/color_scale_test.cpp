// The studio's color_scale: smaller native colour images of the same view, as the rig says, that
// match a box-downsampled native render; the URL key and its errors.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include <gtest/gtest.h>

#include "telemesh/sim/sim_source.hpp"

namespace telemesh::sim {
namespace {

StudioConfig NoiseFree(double color_scale) {
  StudioConfig cfg;
  cfg.noise = false;  // colour noise would differ per pixel between the two sizes
  cfg.color_scale = color_scale;
  return cfg;
}

// 2x2 box average of `src` (even sizes), rounded.
ColorImage Downsample2(const ColorImage& src) {
  ColorImage out;
  out.Resize(src.width() / 2, src.height() / 2);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) {
      int sum[3] = {0, 0, 0};
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const Rgb8& p = src(2 * x + dx, 2 * y + dy);
          sum[0] += p.r;
          sum[1] += p.g;
          sum[2] += p.b;
        }
      }
      out(x, y) = {static_cast<std::uint8_t>((sum[0] + 2) / 4),
                   static_cast<std::uint8_t>((sum[1] + 2) / 4),
                   static_cast<std::uint8_t>((sum[2] + 2) / 4)};
    }
  }
  return out;
}

TEST(ColorScale, HalfScaleMatchesADownsampledNativeRender) {
  const Parallel pool(2);
  auto full = Studio::Create(NoiseFree(1.0), pool);
  auto half = Studio::Create(NoiseFree(0.5), pool);
  ASSERT_TRUE(full) << full.error().ToString();
  ASSERT_TRUE(half) << half.error().ToString();
  FrameSet full_set, half_set;
  ASSERT_TRUE((*full)->Render(3, pool, full_set));
  ASSERT_TRUE((*half)->Render(3, pool, half_set));
  ASSERT_EQ(full_set.frames.size(), half_set.frames.size());
  for (std::size_t c = 0; c < full_set.frames.size(); ++c) {
    const ColorImage& big = full_set.frames[c].color;
    const ColorImage& small = half_set.frames[c].color;
    ASSERT_EQ(big.width() % 2, 0);
    ASSERT_EQ(big.height() % 2, 0);
    // Half the pixels per side, and the rig the pipeline reads says so.
    EXPECT_EQ(small.width(), big.width() / 2) << "camera " << c;
    EXPECT_EQ(small.height(), big.height() / 2) << "camera " << c;
    const PinholeIntrinsics& k = (*half)->rig().sensors[c].color_camera.intrinsics;
    EXPECT_EQ(k.width, small.width());
    EXPECT_EQ(k.height, small.height());
    // Depth is untouched.
    EXPECT_EQ(half_set.frames[c].depth.width(), full_set.frames[c].depth.width());

    // Each small pixel's one sample sits at the centre of the four native pixels it replaces, so
    // it is closer to their mean than to any one of them, and equally close to each (a principal
    // point off by half a pixel would favour one corner); the studio's fine textures keep even
    // neighbouring native pixels a few grey levels apart.
    const ColorImage reference = Downsample2(big);
    const auto mean_abs = [&](auto&& native) {
      double sum = 0, n = 0;
      for (int y = 1; y + 1 < small.height(); ++y) {
        for (int x = 1; x + 1 < small.width(); ++x) {
          const Rgb8& a = small(x, y);
          const Rgb8& b = native(x, y);
          sum += (std::abs(a.r - b.r) + std::abs(a.g - b.g) + std::abs(a.b - b.b)) / 3.0;
          n += 1;
        }
      }
      return sum / n;
    };
    const double to_mean = mean_abs([&](int x, int y) { return reference(x, y); });
    EXPECT_LT(to_mean, 5.0) << "camera " << c << ": mean absolute difference in grey levels";
    double nearest_corner = 1e9, farthest_corner = 0;
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const double d = mean_abs([&](int x, int y) { return big(2 * x + dx, 2 * y + dy); });
        EXPECT_LT(to_mean, d) << "camera " << c << ": native pixel (" << dx << ", " << dy
                              << ") of each 2x2 block matches better than their mean";
        nearest_corner = std::min(nearest_corner, d);
        farthest_corner = std::max(farthest_corner, d);
      }
    }
    EXPECT_LT(farthest_corner, 1.1 * nearest_corner) << "camera " << c << ": not centred";
    std::printf("camera %zu: %.2f grey levels from the 2x2 mean, %.2f to %.2f from its pixels\n", c,
                to_mean, nearest_corner, farthest_corner);
  }
}

TEST(ColorScale, UrlKeySetsItAndBadValuesAreNamed) {
  auto cfg = ParseSimUrl("sim://studio?color_scale=0.25");
  ASSERT_TRUE(cfg) << cfg.error().ToString();
  EXPECT_DOUBLE_EQ(cfg->color_scale, 0.25);
  const Parallel pool(1);
  for (const char* url : {"sim://studio?color_scale=0", "sim://studio?color_scale=1.5",
                          "sim://studio?color_scale=0.5&color=registered"}) {
    auto c = ParseSimUrl(url);
    ASSERT_TRUE(c) << url;
    auto studio = Studio::Create(*c, pool);
    ASSERT_FALSE(studio) << url;
    EXPECT_NE(studio.error().message.find("color_scale"), std::string::npos)
        << studio.error().message;
  }
}

TEST(BodyVoxel, UrlKeyCoarsensTheBodyMeshAndBadValuesAreNamed) {
  const Parallel pool(2);
  const auto body_triangles = [&](const char* url) -> std::size_t {
    auto cfg = ParseSimUrl(url);
    EXPECT_TRUE(cfg) << url;
    if (!cfg) return 0;
    auto studio = Studio::Create(*cfg, pool);
    EXPECT_TRUE(studio) << url << ": " << studio.error().ToString();
    if (!studio) return 0;
    const SceneGeometry& g = (*studio)->scene().geometry;
    return g.triangles.size() - g.static_triangles;
  };
  const std::size_t fine = body_triangles("sim://studio?body_voxel=0.01");
  const std::size_t coarse = body_triangles("sim://studio?body_voxel=0.015");
  std::printf("body triangles: %zu at 1 cm, %zu at 1.5 cm\n", fine, coarse);
  // Surface nets: the triangle count goes with 1 / voxel^2.
  EXPECT_GT(fine, 30000u);
  EXPECT_NEAR(static_cast<double>(coarse) / static_cast<double>(fine), 1.0 / 2.25, 0.08);
  auto bad = ParseSimUrl("sim://studio?body_voxel=0.2");
  ASSERT_TRUE(bad);
  auto studio = Studio::Create(*bad, pool);
  ASSERT_FALSE(studio);
  EXPECT_NE(studio.error().message.find("0.2"), std::string::npos) << studio.error().message;
}

}  // namespace
}  // namespace telemesh::sim
