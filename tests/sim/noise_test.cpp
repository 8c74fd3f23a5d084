// The depth noise models against their own specification: render a flat wall at 1, 2 and 3 m, add
// noise, and compare the measured axial sigma with AxialSigmaM (within 10 %).
#include <cmath>

#include <gtest/gtest.h>

#include "telemesh/sim/random.hpp"
#include "telemesh/sim/rig_preset.hpp"
#include "telemesh/sim/sensor.hpp"

namespace telemesh::sim {
namespace {

struct Measured {
  double sigma = 0, expected = 0;
  std::size_t n = 0;
};

// A 20 m wall through the point `distance` ahead, turned 20 degrees about the vertical so that
// disparity and depth vary across the image (quantization then averages to step^2 / 12, as the
// model assumes).
Measured MeasureWall(const SensorProfile& profile, double distance, std::uint64_t seed) {
  const Parallel pool(1);
  SceneGeometry wall;
  const Eigen::Vector3f c(0.0f, static_cast<float>(distance), 1.0f);
  const float a = 20.0f * 3.14159265f / 180.0f;
  const Eigen::Vector3f u(std::cos(a), std::sin(a), 0.0f), v(0, 0, 1);  // in-plane directions
  const float h = 10.0f;
  // Counter-clockwise seen from the camera at the origin (looking +y).
  wall.AddQuad(c - h * u - h * v, c + h * u - h * v, c + h * u + h * v, c - h * u + h * v,
               Material::kWall);
  const Transform3d T_world_cam = LookAt({0, 0, 1}, {0, 1, 1});
  ViewRenderer renderer;
  DepthView clean;
  renderer.RenderDepth(wall, profile.depth_camera, T_world_cam, pool, clean);
  NoiseScratch scratch;
  DepthImage noisy;
  ApplyDepthNoise(profile, clean, true, StreamKey(seed, 0, 0, 1), pool, scratch, noisy);
  Measured m;
  double se = 0, sx = 0;
  const int w = clean.depth.width(), hh = clean.depth.height();
  for (int y = hh / 4; y < 3 * hh / 4; ++y) {
    for (int x = w / 4; x < 3 * w / 4; ++x) {
      const float z = clean.depth(x, y);
      if (!(z > 0) || noisy.raw(x, y) == 0) continue;
      const double e = noisy.MetresAt(x, y) - z;
      const double s = AxialSigmaM(profile, z, clean.cos_incidence(x, y));
      se += e * e;
      sx += s * s;
      ++m.n;
    }
  }
  m.sigma = std::sqrt(se / static_cast<double>(m.n));
  m.expected = std::sqrt(sx / static_cast<double>(m.n));
  return m;
}

class NoiseSpec : public ::testing::TestWithParam<const char*> {};

TEST_P(NoiseSpec, SigmaWithinTenPercentAt123m) {
  auto profile = GetSensorProfile(GetParam());
  ASSERT_TRUE(profile) << profile.error().ToString();
  // Outliers are not part of sigma: switch speckle off; the wall is flat, bright and frontal enough
  // for no dropouts or flying pixels inside the measured region.
  profile->stereo.speckle_prob = 0.0;
  for (const double d : {1.0, 2.0, 3.0}) {
    const Measured m = MeasureWall(*profile, d, 7);
    ASSERT_GT(m.n, 5000u) << GetParam() << " at " << d << " m";
    EXPECT_NEAR(m.sigma / m.expected, 1.0, 0.10)
        << GetParam() << " at " << d << " m: measured " << m.sigma * 1e3 << " mm, model "
        << m.expected * 1e3 << " mm";
  }
}

INSTANTIATE_TEST_SUITE_P(Profiles, NoiseSpec,
                         ::testing::Values("kinect-v2", "kinect-v1", "realsense-d435", "zed-mini"));

TEST(NoiseSpec, StereoSigmaFollowsZSquaredOverFocalTimesBaseline) {
  auto p = GetSensorProfile("realsense-d435");
  ASSERT_TRUE(p);
  const double fb = p->depth_camera.intrinsics.fx * p->stereo.baseline_m;
  for (const double z : {1.0, 2.0, 3.0}) {
    const double q = 1.0 / p->stereo.subpixel;
    const double sd =
        std::sqrt(p->stereo.sigma_disparity_px * p->stereo.sigma_disparity_px + q * q / 12);
    EXPECT_NEAR(AxialSigmaM(*p, z, 1.0), std::hypot(z * z * sd / fb, 0.001 / std::sqrt(12.0)),
                1e-9);
  }
}

TEST(NoiseSpec, TimeOfFlightSigmaGrowsWithDepthAndIncidence) {
  auto p = GetSensorProfile("kinect-v2");
  ASSERT_TRUE(p);
  EXPECT_LT(AxialSigmaM(*p, 1.0, 1.0), AxialSigmaM(*p, 2.0, 1.0));
  EXPECT_LT(AxialSigmaM(*p, 2.0, 1.0), AxialSigmaM(*p, 3.0, 1.0));
  EXPECT_LT(AxialSigmaM(*p, 2.0, 1.0), AxialSigmaM(*p, 2.0, std::cos(70.0 * 3.14159265 / 180.0)));
}

TEST(Random, GaussAndTriangularHaveUnitVarianceAndZeroMean) {
  double s = 0, s2 = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double g = Gauss(Mix64(static_cast<std::uint64_t>(i)));
    s += g;
    s2 += g * g;
  }
  EXPECT_NEAR(s / n, 0.0, 0.01);
  EXPECT_NEAR(s2 / n, 1.0, 0.01);
  s = s2 = 0;
  for (int i = 0; i < n; ++i) {
    const double g =
        Triangular(static_cast<std::uint32_t>(Mix64(static_cast<std::uint64_t>(i)) >> 7));
    s += g;
    s2 += g * g;
  }
  EXPECT_NEAR(s / n, 0.0, 0.01);
  EXPECT_NEAR(s2 / n, 1.0, 0.01);
}

}  // namespace
}  // namespace telemesh::sim
