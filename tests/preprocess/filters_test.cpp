// Range gate, hole filling, bilateral / joint bilateral and temporal median (depth_filter.hpp).
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "telemesh/preprocess/depth_filter.hpp"

namespace telemesh::preprocess {
namespace {

DepthImage Constant(int w, int h, std::uint16_t mm) {
  DepthImage d;
  d.raw = Image<std::uint16_t>(w, h, mm);
  return d;
}

// Left half at `near_mm`, right half at `far_mm`.
DepthImage Step(int w, int h, std::uint16_t near_mm, std::uint16_t far_mm) {
  DepthImage d = Constant(w, h, far_mm);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w / 2; ++x) d.raw(x, y) = near_mm;
  return d;
}

double StdDev(const DepthImage& d, int x0, int x1) {
  double s = 0, s2 = 0;
  int n = 0;
  for (int y = 0; y < d.height(); ++y) {
    for (int x = x0; x < x1; ++x) {
      const double v = d.raw(x, y);
      s += v;
      s2 += v * v;
      ++n;
    }
  }
  return std::sqrt(s2 / n - (s / n) * (s / n));
}

TEST(GateDepth, ZeroesOutsideTheRange) {
  DepthImage d = Constant(10, 1, 0);
  for (int x = 0; x < 10; ++x) d.raw(x, 0) = static_cast<std::uint16_t>(500 * x);
  EXPECT_EQ(GateDepth(d, 1.0f, 3.0f), 4);  // 500 and 3500..4500 go; 0 stays a hole, not counted
  EXPECT_EQ(d.raw(1, 0), 0);
  EXPECT_EQ(d.raw(2, 0), 1000);
  EXPECT_EQ(d.raw(6, 0), 3000);
  EXPECT_EQ(d.raw(7, 0), 0);
}

TEST(FillHoles, FillsIsolatedHolesOnAPlane) {
  DepthImage d = Constant(64, 48, 2000);
  std::mt19937 rng(3);
  int holes = 0;
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x)
      if (rng() % 10 == 0) {
        d.raw(x, y) = 0;
        ++holes;
      }
  Image<std::uint16_t> scratch;
  Parallel pool(2);
  EXPECT_EQ(FillHoles(d, {}, scratch, pool), holes);
  for (std::uint16_t v : d.raw.pixels()) EXPECT_EQ(v, 2000);
}

TEST(FillHoles, EdgeGuardKeepsSilhouettesFreeOfFlyingDepths) {
  // A column of holes on the boundary between a person at 1 m and a wall at 2.5 m.
  const auto run = [](float spread) {
    DepthImage d = Step(32, 16, 1000, 2500);
    for (int y = 0; y < 16; ++y) d.raw(16, y) = 0;
    Image<std::uint16_t> scratch;
    Parallel pool(1);
    FillHoles(d, {.max_spread_m = spread}, scratch, pool);
    int flying = 0;
    for (int y = 0; y < 16; ++y) {
      const int v = d.raw(16, y);
      if (v != 0 && std::abs(v - 1000) > 30 && std::abs(v - 2500) > 30) ++flying;
    }
    return flying;
  };
  EXPECT_EQ(run(0.03f), 0);  // every filled pixel takes one surface's depth
  EXPECT_EQ(run(0.0f), 16);  // the published average puts every one between the surfaces
}

TEST(FillHoles, LeavesLargeHolesAlone) {
  DepthImage d = Constant(40, 40, 1500);
  for (int y = 10; y < 30; ++y)
    for (int x = 10; x < 30; ++x) d.raw(x, y) = 0;
  Image<std::uint16_t> scratch;
  Parallel pool(1);
  const std::int64_t filled = FillHoles(d, {.radius = 2, .min_valid = 4}, scratch, pool);
  EXPECT_GT(filled, 0);
  EXPECT_EQ(d.raw(20, 20), 0);  // deeper than the window into the hole
}

TEST(BilateralFilter, SmoothsNoiseAndKeepsDepthEdges) {
  DepthImage d = Step(80, 60, 1000, 2000);
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      const float sigma_mm = x < 40 ? 2.0f : 8.0f;  // noise grows with depth
      d.raw(x, y) = static_cast<std::uint16_t>(std::lround(d.raw(x, y) + sigma_mm * noise(rng)));
    }
  const double before_near = StdDev(d, 5, 35), before_far = StdDev(d, 45, 75);
  Image<std::uint16_t> scratch;
  Parallel pool(2);
  BilateralFilter(d, {.radius = 3, .sigma_px = 2.0f, .sigma_depth_m = 0.005f}, scratch, pool);
  EXPECT_LT(StdDev(d, 5, 35), before_near / 2);
  EXPECT_LT(StdDev(d, 45, 75), before_far / 2);
  for (int y = 0; y < 60; ++y) {
    EXPECT_NEAR(d.raw(39, y), 1000, 10) << y;  // next to the 1 m step, nothing bleeds across
    EXPECT_NEAR(d.raw(40, y), 2000, 30) << y;
  }
}

TEST(JointBilateralFilter, ColourEdgesStopSmoothingThatDepthAloneWouldDo) {
  // A 15 mm step at 1 m (inside the range kernel) that the colour image shows as an edge.
  const auto step_after = [](bool joint) {
    DepthImage d = Step(60, 20, 1000, 1015);
    ColorImage guide(60, 20, Rgb8{200, 40, 40});
    for (int y = 0; y < 20; ++y)
      for (int x = 30; x < 60; ++x) guide(x, y) = Rgb8{30, 30, 220};
    Image<std::uint16_t> scratch;
    Parallel pool(1);
    const BilateralConfig config{.radius = 3, .sigma_px = 2.0f, .sigma_depth_m = 0.02f};
    if (joint) {
      EXPECT_TRUE(JointBilateralFilter(d, guide, config, scratch, pool).has_value());
    } else {
      BilateralFilter(d, config, scratch, pool);
    }
    return static_cast<int>(d.raw(30, 10)) - static_cast<int>(d.raw(29, 10));
  };
  EXPECT_GE(step_after(true), 14);
  EXPECT_LT(step_after(false), 10);
}

TEST(JointBilateralFilter, RefusesAGuideOfAnotherSize) {
  DepthImage d = Constant(8, 8, 1000);
  ColorImage guide(16, 8);
  Image<std::uint16_t> scratch;
  Parallel pool(1);
  const Status s = JointBilateralFilter(d, guide, {}, scratch, pool);
  ASSERT_FALSE(s.has_value());
  EXPECT_NE(s.error().message.find("guide image is 16x8 but the depth image is 8x8"),
            std::string::npos)
      << s.error().message;
}

TEST(TemporalMedian, RemovesOneFrameOutliersAndFillsDropouts) {
  TemporalMedian median;
  DepthImage f = Constant(4, 1, 1500);
  median.Apply(f);
  median.Apply(f);
  DepthImage spike = Constant(4, 1, 1500);
  spike.raw(0, 0) = 900;  // impulse
  spike.raw(1, 0) = 0;    // dropout
  median.Apply(spike);
  EXPECT_EQ(spike.raw(0, 0), 1500);
  EXPECT_EQ(spike.raw(1, 0), 1500);
  EXPECT_EQ(spike.raw(2, 0), 1500);
  // A real change that persists wins from the second frame on.
  DepthImage moved = Constant(4, 1, 1200);
  median.Apply(moved);
  EXPECT_EQ(moved.raw(2, 0), 1500);  // 1500, 1500, 1200 -> 1500
  DepthImage moved2 = Constant(4, 1, 1200);
  median.Apply(moved2);
  EXPECT_EQ(moved2.raw(2, 0), 1200);  // 1500, 1200, 1200 -> 1200
  // A new size restarts the history: the frame passes through unchanged.
  DepthImage other = Constant(2, 2, 700);
  median.Apply(other);
  EXPECT_EQ(other.raw(0, 0), 700);
}

}  // namespace
}  // namespace telemesh::preprocess
