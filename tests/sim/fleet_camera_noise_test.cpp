// The robot cameras' sensor noise: zero-mean with the configured sigma, fresh per image, and off
// gives the noise-free rendering (the shaded view plus the sky) exactly.
#include <cmath>
#include <cstdint>
#include <cstdio>

#include <gtest/gtest.h>

#include "telemesh/sim/fleet.hpp"
#include "telemesh/sim/sim_source.hpp"

namespace telemesh::sim {
namespace {

struct NoiseStats {
  double mean = 0, sd = 0;
  std::size_t n = 0;
};

// Statistics of noisy - clean over the channels of pixels whose clean value cannot clip.
NoiseStats Diff(const ColorImage& noisy, const ColorImage& clean, std::vector<int>* field) {
  double s = 0, s2 = 0;
  std::size_t n = 0;
  const auto* a = reinterpret_cast<const std::uint8_t*>(noisy.data());
  const auto* b = reinterpret_cast<const std::uint8_t*>(clean.data());
  const std::size_t m =
      3 * static_cast<std::size_t>(clean.width()) * static_cast<std::size_t>(clean.height());
  if (field) field->assign(m, 0);
  for (std::size_t i = 0; i < m; ++i) {
    const int d = int(a[i]) - int(b[i]);
    if (field) (*field)[i] = d;
    if (b[i] < 20 || b[i] > 235) continue;
    s += d;
    s2 += double(d) * d;
    ++n;
  }
  NoiseStats r;
  r.n = n;
  r.mean = s / double(n);
  r.sd = std::sqrt(s2 / double(n) - r.mean * r.mean);
  return r;
}

struct Fleets {
  std::unique_ptr<Fleet> noisy, clean;
};

Fleets Make(double dn, const Parallel& pool) {
  FleetConfig c;
  c.robots = 2;
  c.camera_noise_dn = dn;
  auto noisy = Fleet::Create(c, pool);
  c.camera_noise = false;
  auto clean = Fleet::Create(c, pool);
  EXPECT_TRUE(noisy && clean);
  return {std::move(*noisy), std::move(*clean)};
}

TEST(FleetCameraNoise, ZeroMeanWithTheConfiguredSigma) {
  const Parallel pool(2);
  for (const double dn : {1.5, 4.0}) {
    Fleets f = Make(dn, pool);
    ColorImage a, b;
    for (int cam = 0; cam < kFleetCameras; ++cam) {
      f.noisy->RenderCamera(1, cam, 2.0, pool, a);
      f.clean->RenderCamera(1, cam, 2.0, pool, b);
      const NoiseStats s = Diff(a, b, nullptr);
      ASSERT_GT(s.n, 500000u) << cam;
      std::printf("sigma %.1f camera %d: mean %+.4f sd %.4f over %zu values\n", dn, cam, s.mean,
                  s.sd, s.n);
      // The draw is rounded to whole grey levels: its variance gains up to 1/12.
      EXPECT_LT(std::abs(s.mean), 0.03) << "dn " << dn << " cam " << cam;
      EXPECT_GT(s.sd, 0.97 * dn) << "dn " << dn << " cam " << cam;
      EXPECT_LT(s.sd, 1.03 * std::sqrt(dn * dn + 1.0 / 12.0)) << "dn " << dn << " cam " << cam;
    }
  }
}

TEST(FleetCameraNoise, FreshPerImageAndDeterministic) {
  const Parallel pool(2);
  Fleets f = Make(1.5, pool);
  ColorImage a, b;
  std::vector<int> n1, n2, n3, n_robot;
  f.noisy->RenderCamera(0, 0, 2.0, pool, a);
  f.clean->RenderCamera(0, 0, 2.0, pool, b);
  Diff(a, b, &n1);
  f.noisy->RenderCamera(0, 0, 2.1, pool, a);
  f.clean->RenderCamera(0, 0, 2.1, pool, b);
  Diff(a, b, &n2);
  f.noisy->RenderCamera(1, 0, 2.0, pool, a);
  f.clean->RenderCamera(1, 0, 2.0, pool, b);
  Diff(a, b, &n_robot);
  // The same image again, on one thread: the same noise.
  const Parallel one(1);
  f.noisy->RenderCamera(0, 0, 2.0, one, a);
  f.clean->RenderCamera(0, 0, 2.0, one, b);
  Diff(a, b, &n3);
  EXPECT_EQ(n1, n3);
  const auto corr = [](const std::vector<int>& x, const std::vector<int>& y) {
    double sxy = 0, sxx = 0, syy = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      sxy += double(x[i]) * y[i];
      sxx += double(x[i]) * x[i];
      syy += double(y[i]) * y[i];
    }
    return sxy / std::sqrt(sxx * syy);
  };
  EXPECT_LT(std::abs(corr(n1, n2)), 0.02) << "noise of the next image is not fresh";
  EXPECT_LT(std::abs(corr(n1, n_robot)), 0.02) << "two robots share their noise";
}

TEST(FleetCameraNoise, OffIsTheNoiseFreeRenderingWithSky) {
  const Parallel pool(2);
  FleetConfig c;
  c.robots = 1;
  c.camera_noise = false;
  auto f = Fleet::Create(c, pool);
  ASSERT_TRUE(f);
  ColorImage img, ref;
  for (int cam = 0; cam < kFleetCameras; ++cam) {
    (*f)->RenderCamera(0, cam, 3.0, pool, img);
    // The renderer alone, noise-free: every surface pixel must be untouched; the rest is sky.
    ViewRenderer r;
    r.RenderColor((*f)->terrain().geometry, (*f)->camera(),
                  (*f)->PoseAt(0, 3.0) * (*f)->T_base_cam(cam), Lighting{}, 0.0f, 0, pool, ref);
    ASSERT_EQ(img.width(), ref.width());
    std::size_t surface = 0, sky = 0;
    for (std::size_t i = 0; i < ref.size(); ++i) {
      const Rgb8 p = ref.data()[i], q = img.data()[i];
      if (p.r == 0 && p.g == 0 && p.b == 0) {
        ++sky;
        EXPECT_GT(q.b, 200);
      } else {
        ++surface;
        ASSERT_TRUE(p.r == q.r && p.g == q.g && p.b == q.b) << "cam " << cam << " pixel " << i;
      }
    }
    EXPECT_GT(surface, 50000u);
    EXPECT_GT(sky, 10000u);
  }
}

// The robots are not RGB-D sources: opening them as one names the robot source that streams them.
TEST(FleetCameraNoise, TerrainAsAnRgbdSourceNamesTheRobotSource) {
  const Parallel pool(1);
  for (const char* url : {"sim://terrain?robot=2", "sim://fleet?robots=3"}) {
    auto s = OpenSimSource(url, pool);
    ASSERT_FALSE(s) << url;
    EXPECT_EQ(s.error().code, ErrorCode::kUnsupported);
    EXPECT_NE(s.error().message.find("telemesh fleet robot --source sim://terrain?robot=K"),
              std::string::npos)
        << s.error().message;
  }
}

}  // namespace
}  // namespace telemesh::sim
