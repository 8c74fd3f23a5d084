#include "telemesh/preprocess/depth_filter.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace telemesh::preprocess {
namespace {

TEST(FlyingPixels, EdgePixelsGoSurfacesStay) {
  // A 1 m foreground square on a 3 m background, with a column of flying pixels (2 m) along its
  // right edge.
  DepthImage d{Image<std::uint16_t>(64, 48, 3000), 1000.0f};
  for (int y = 10; y < 30; ++y)
    for (int x = 10; x < 30; ++x) d.raw(x, y) = 1000;
  for (int y = 10; y < 30; ++y) d.raw(30, y) = 2000;
  // A slanted plane: 5 mm steps between neighbours are a surface, not an edge.
  for (int x = 40; x < 60; ++x)
    for (int y = 0; y < 48; ++y) d.raw(x, y) = static_cast<std::uint16_t>(2000 + 5 * x);
  Image<std::uint16_t> scratch;
  const std::int64_t removed = RemoveFlyingPixels(d, {}, scratch, Parallel(2));
  for (int y = 10; y < 30; ++y) EXPECT_EQ(d.raw(30, y), 0) << y;  // the flying column is gone
  EXPECT_EQ(d.raw(20, 20), 1000);                                 // inside the square stays
  EXPECT_EQ(d.raw(5, 5), 3000);                                   // the background stays
  EXPECT_EQ(d.raw(50, 20), 2000 + 5 * 50);                        // the slanted plane stays
  for (int x = 41; x < 59; ++x)
    for (int y = 0; y < 48; ++y)
      ASSERT_NE(d.raw(x, y), 0) << x << "," << y;  // no step inside the slant is an edge
  EXPECT_EQ(removed, 24);  // the flying column and the square's four corners (ambiguous diagonally)
  // The square's own border and the background beside it are surfaces ending, not flying.
  for (int y = 11; y < 29; ++y) {
    EXPECT_EQ(d.raw(10, y), 1000) << y;
    EXPECT_EQ(d.raw(29, y), 1000) << y;
    EXPECT_EQ(d.raw(9, y), 3000) << y;
    EXPECT_EQ(d.raw(31, y), 3000) << y;
  }
}

TEST(FlyingPixels, HolesAreNotEdges) {
  DepthImage d{Image<std::uint16_t>(16, 16, 1500), 1000.0f};
  d.raw(8, 8) = 0;
  Image<std::uint16_t> scratch;
  EXPECT_EQ(RemoveFlyingPixels(d, {}, scratch, Parallel(2)), 0);
  EXPECT_EQ(d.raw(7, 8), 1500);
}

// Rectangles of surfaces at 0.8 - 3.5 m on a 2.5 m background, with 3 % holes and 2 % values the
// gate removes (0.2 m and 4.2 m): every kind of pixel the fused clean-up must treat as the
// two-step one does, edges and image borders included.
DepthImage ClutteredScene(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> px(0, w - 1), py(0, h - 1), depth(800, 3500);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  DepthImage d{Image<std::uint16_t>(w, h, 2500), 1000.0f};
  for (int r = 0; r < 12; ++r) {
    const int x0 = px(rng), y0 = py(rng), x1 = std::min(w, x0 + 3 + px(rng) / 3),
              y1 = std::min(h, y0 + 3 + py(rng) / 3);
    const auto z = static_cast<std::uint16_t>(depth(rng));
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) d.raw(x, y) = static_cast<std::uint16_t>(z + 2 * (x - x0));
  }
  for (std::uint16_t& v : d.raw.pixels()) {
    const float t = u(rng);
    if (t < 0.03f)
      v = 0;
    else if (t < 0.04f)
      v = 200;
    else if (t < 0.05f)
      v = 4200;
  }
  return d;
}

// GateDepth then RemoveFlyingPixels on the whole image: the reference for the fused clean-up.
DepthImage TwoStep(const DepthImage& in, float lo, float hi, bool flying) {
  DepthImage d = in;
  GateDepth(d, lo, hi);
  Image<std::uint16_t> scratch;
  if (flying) RemoveFlyingPixels(d, {}, scratch, Parallel(1));
  return d;
}

TEST(FusedCleanup, InsideTheBoxItIsGateThenFlyingPixelsBitForBitAndZeroOutside) {
  const int w = 97, h = 61;
  const DepthImage in = ClutteredScene(w, h, 5);
  const float lo = 0.5f, hi = 4.0f;
  const FlyingPixelConfig flying;
  for (bool fly : {true, false}) {
    const DepthImage ref = TwoStep(in, lo, hi, fly);
    const DepthImage gated = TwoStep(in, lo, hi, false);
    // The whole image, boxes on each border and corner, an interior one, one past the image
    // (clipped), one column, and an empty one.
    for (const PixelBox box :
         {PixelBox{0, 0, w, h}, PixelBox{0, 0, 10, h}, PixelBox{90, 0, w, h},
          PixelBox{0, 55, 40, h}, PixelBox{0, 0, 1, 1}, PixelBox{30, 20, 60, 40},
          PixelBox{-5, -5, 200, 200}, PixelBox{50, 0, 51, h}, PixelBox{40, 40, 40, 50}}) {
      for (int threads : {1, 2}) {
        DepthImage out;
        Image<std::uint16_t> scratch;
        const std::int64_t removed = GateAndRemoveFlyingPixels(
            in, lo, hi, fly ? &flying : nullptr, box, out, scratch, Parallel(threads));
        ASSERT_EQ(out.width(), w);
        ASSERT_EQ(out.height(), h);
        EXPECT_EQ(out.units_per_m, in.units_per_m);
        std::int64_t expected_removed = 0, differ = 0;
        for (int y = 0; y < h; ++y) {
          for (int x = 0; x < w; ++x) {
            const bool inside = x >= box.x0 && x < box.x1 && y >= box.y0 && y < box.y1;
            differ += out.raw(x, y) != (inside ? ref.raw(x, y) : std::uint16_t{0});
            expected_removed += inside && gated.raw(x, y) != 0 && ref.raw(x, y) == 0;
          }
        }
        EXPECT_EQ(differ, 0) << "box " << box.x0 << "," << box.y0 << " - " << box.x1 << ","
                             << box.y1 << ", threads " << threads << ", flying " << fly;
        EXPECT_EQ(removed, expected_removed);
      }
    }
    // In place (in == out), as the pipeline does after undistortion.
    DepthImage same = in;
    Image<std::uint16_t> scratch;
    GateAndRemoveFlyingPixels(same, lo, hi, fly ? &flying : nullptr, {0, 0, w, h}, same, scratch,
                              Parallel(2));
    EXPECT_EQ(same.raw.pixels().size(), ref.raw.pixels().size());
    EXPECT_TRUE(
        std::equal(same.raw.pixels().begin(), same.raw.pixels().end(), ref.raw.pixels().begin()));
  }
  // The scene has flying pixels to find, so the comparison above is not vacuous.
  const DepthImage gated = TwoStep(in, lo, hi, false), ref = TwoStep(in, lo, hi, true);
  std::int64_t flown = 0;
  for (std::size_t i = 0; i < ref.raw.size(); ++i)
    flown += gated.raw.data()[i] != 0 && ref.raw.data()[i] == 0;
  EXPECT_GT(flown, 20);
}

TEST(FusedCleanup, GateRangeKeepsWhatGateDepthKeeps) {
  DepthImage d{Image<std::uint16_t>(2000, 1, 0), 1000.0f};
  for (int x = 0; x < 2000; ++x) d.raw(x, 0) = static_cast<std::uint16_t>(x * 33);
  for (const auto& [lo, hi] :
       {std::pair{0.0f, 0.0f}, std::pair{0.3f, 4.5f}, std::pair{0.4567f, 1.2345f},
        std::pair{70.0f, 80.0f}, std::pair{2.0f, 1.0f}}) {
    DepthImage gated = d;
    GateDepth(gated, lo, hi);
    const RawRange r = GateRange(d.units_per_m, lo, hi);
    for (int x = 0; x < 2000; ++x) {
      const std::uint16_t v = d.raw(x, 0);
      EXPECT_EQ(gated.raw(x, 0) != 0, v >= r.lo && v <= r.hi) << v << " in " << lo << " - " << hi;
    }
  }
}

TEST(ForegroundBoxes, AreTheTightBoundsOfTheirPixels) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const int w = 37 + trial, h = 23 + trial / 2;
    MaskImage mask(w, h, 0);
    DepthImage depth{Image<std::uint16_t>(w, h, 0), 1000.0f};
    std::uniform_int_distribution<int> px(0, w - 1), py(0, h - 1);
    const int n = trial % 5 == 0 ? 0 : trial;                        // some empty
    for (int i = 0; i < n; ++i) depth.raw(px(rng), py(rng)) = 3000;  // outside the range below
    for (int i = 0; i < n; ++i) {
      const int x = px(rng), y = py(rng);
      mask(x, y) = 1;
      depth.raw(x, y) = 1500;
    }
    PixelBox want{w, h, 0, 0};
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        if (mask(x, y) != 0)
          want = {std::min(want.x0, x), std::min(want.y0, y), std::max(want.x1, x + 1),
                  std::max(want.y1, y + 1)};
    for (const PixelBox got : {NonZeroBox(mask), DepthRangeBox(depth, {1000, 2000})}) {
      if (n == 0) {
        EXPECT_TRUE(got.empty());
        continue;
      }
      EXPECT_EQ(got.x0, want.x0);
      EXPECT_EQ(got.y0, want.y0);
      EXPECT_EQ(got.x1, want.x1);
      EXPECT_EQ(got.y1, want.y1);
    }
  }
}

}  // namespace
}  // namespace telemesh::preprocess
