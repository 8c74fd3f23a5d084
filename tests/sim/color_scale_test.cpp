// The studio's color_scale: smaller native colour images of the same view, as the rig says, that
// match a box-downsampled native render; the URL key and its errors.
#include <cmath>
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

    // One sample at each small pixel's centre against the mean of the four native pixels it
    // covers: equal on smooth surfaces, apart only along edges and fine texture. A half-pixel
    // shift (a wrong principal point) would double the error on every edge of the image.
    const ColorImage reference = Downsample2(big);
    double sum_abs = 0;
    std::size_t far_off = 0;
    for (int y = 0; y < small.height(); ++y) {
      for (int x = 0; x < small.width(); ++x) {
        const Rgb8& a = small(x, y);
        const Rgb8& b = reference(x, y);
        const int d = std::abs(a.r - b.r) + std::abs(a.g - b.g) + std::abs(a.b - b.b);
        sum_abs += d / 3.0;
        if (d > 3 * 40) ++far_off;
      }
    }
    const double pixels = static_cast<double>(small.width()) * small.height();
    const double mean_abs = sum_abs / pixels;
    EXPECT_LT(mean_abs, 3.0) << "camera " << c << ": mean absolute difference in grey levels";
    EXPECT_LT(static_cast<double>(far_off) / pixels, 0.02) << "camera " << c;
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

}  // namespace
}  // namespace telemesh::sim
