// The noise models' other features, measured on the studio: ToF flying pixels at depth edges and
// dropouts on dark surfaces, stereo occlusion shadows, and temporal independence.
#include <cmath>

#include <gtest/gtest.h>

#include "telemesh/sim/random.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::sim {
namespace {

struct Views {
  std::unique_ptr<Studio> studio;
  FrameSet set;
  StudioTruth truth;
};

Views RenderStudio(const char* profile, std::int64_t frame = 0) {
  const Parallel pool(2);
  StudioConfig cfg;
  cfg.profile = profile;
  cfg.color = ColorMode::kNone;
  cfg.motion = Motion::kIdle;
  Views v;
  auto s = Studio::Create(cfg, pool);
  EXPECT_TRUE(s) << s.error().ToString();
  v.studio = std::move(*s);
  EXPECT_TRUE(v.studio->Render(frame, pool, v.set, &v.truth));
  return v;
}

TEST(NoiseFeatures, TimeOfFlightFlyingPixelsAndDarkDropouts) {
  Views v = RenderStudio("kinect-v2");
  const SensorProfile& p = v.studio->profile();
  const DepthView& clean = v.truth.views[0];
  const DepthImage& noisy = v.set.frames[0].depth;
  const int w = clean.depth.width(), h = clean.depth.height();
  std::size_t edge = 0, flying = 0, dark = 0, dark_dropped = 0;
  const float cos_grazing = static_cast<float>(std::cos(p.tof.grazing_deg * M_PI / 180));
  for (int y = 1; y + 1 < h; ++y) {
    for (int x = 1; x + 1 < w; ++x) {
      const float z = clean.depth(x, y);
      if (!(z > p.min_depth_m && z < p.max_depth_m) || clean.cos_incidence(x, y) < cos_grazing)
        continue;
      float jump = 0;
      for (const auto& [dx, dy] :
           {std::pair{-1, 0}, std::pair{1, 0}, std::pair{0, -1}, std::pair{0, 1}}) {
        const float zn = clean.depth(x + dx, y + dy);
        if (zn > 0) jump = std::max(jump, std::abs(zn - z));
      }
      const bool is_dark = clean.albedo(x, y) < p.tof.dark_albedo;
      if (is_dark && jump < 0.01f) {
        ++dark;
        dark_dropped += noisy.raw(x, y) == 0 ? 1 : 0;
      }
      // A mixed pixel lies between the surfaces; when the mix falls beyond the range it is gated to
      // 0. Either way it is far from the true depth (all but ~1 % of mixes at these jumps). Near
      // side of the edge only (z < 2.5 m, sigma < 4 mm), so 5 sigma of ordinary noise is told from
      // a mix.
      if (!is_dark && z < 2.5f && jump > 0.5f) {
        ++edge;
        const double five_sigma = 5.0 * AxialSigmaM(p, z, clean.cos_incidence(x, y));
        flying += noisy.raw(x, y) == 0 || std::abs(noisy.MetresAt(x, y) - z) > five_sigma ? 1 : 0;
      }
    }
  }
  ASSERT_GT(edge, 200u);
  EXPECT_NEAR(static_cast<double>(flying) / static_cast<double>(edge), p.tof.flying_prob, 0.08)
      << flying << " of " << edge;
  // Hair (albedo 0.07) drops with probability 0.6 (1 - 0.07 / 0.12) = 0.25.
  ASSERT_GT(dark, 200u);
  const double expected =
      p.tof.dark_dropout * (1.0 - MaterialLuminance(Material::kHair) / p.tof.dark_albedo);
  EXPECT_NEAR(static_cast<double>(dark_dropped) / static_cast<double>(dark), expected, 0.06)
      << dark_dropped << " of " << dark;
}

TEST(NoiseFeatures, StereoShadowsLieLeftOfForegroundEdges) {
  // The second view is at +baseline along x, so the background just left of a nearer object is
  // hidden from it.
  Views v = RenderStudio("realsense-d435");
  const SensorProfile& p = v.studio->profile();
  const DepthView& clean = v.truth.views[0];
  const DepthImage& noisy = v.set.frames[0].depth;
  const double fb = p.depth_camera.intrinsics.fx * p.stereo.baseline_m;
  std::size_t expected_shadow = 0, shadowed = 0;
  for (int y = 0; y < clean.depth.height(); ++y) {
    for (int x = 1; x < clean.depth.width(); ++x) {
      // A left edge of the person: background at x - 1, person at x.
      if (clean.labels(x, y) != 0 || clean.labels(x - 1, y) == 0) continue;
      const double d_fg = fb / clean.depth(x, y), d_bg = fb / clean.depth(x - 1, y);
      const int width =
          static_cast<int>(std::floor(d_fg - d_bg)) - 1;  // shadow width in pixels, minus rounding
      for (int k = 1; k <= width && x - k >= 0; ++k) {
        if (clean.labels(x - k, y) == 0) break;
        ++expected_shadow;
        shadowed += noisy.raw(x - k, y) == 0 ? 1 : 0;
      }
    }
  }
  ASSERT_GT(expected_shadow, 500u);
  EXPECT_GT(static_cast<double>(shadowed) / static_cast<double>(expected_shadow), 0.97);
}

TEST(NoiseFeatures, NoiseIsFreshEveryFrame) {
  // Temporal noise: the errors of two frames of the same static background are uncorrelated.
  Views a = RenderStudio("kinect-v2", 0), b = RenderStudio("kinect-v2", 1);
  const DepthView& clean = a.truth.views[0];
  double sab = 0, saa = 0, sbb = 0;
  std::size_t n = 0;
  for (int y = 0; y < clean.depth.height(); ++y) {
    for (int x = 0; x < clean.depth.width(); ++x) {
      if (clean.labels(x, y) != kBodyIndexNone) continue;
      const DepthImage &da = a.set.frames[0].depth, &db = b.set.frames[0].depth;
      if (da.raw(x, y) == 0 || db.raw(x, y) == 0) continue;
      const double ea = da.MetresAt(x, y) - clean.depth(x, y),
                   eb = db.MetresAt(x, y) - clean.depth(x, y);
      if (std::abs(ea) > 0.05 || std::abs(eb) > 0.05) continue;  // flying pixels
      sab += ea * eb;
      saa += ea * ea;
      sbb += eb * eb;
      ++n;
    }
  }
  ASSERT_GT(n, 10000u);
  EXPECT_LT(std::abs(sab / std::sqrt(saa * sbb)), 0.05);
}

}  // namespace
}  // namespace telemesh::sim
