#include "telemesh/sim/sensor.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace {

constexpr double kPi = std::numbers::pi;

CameraModel Pinhole(int w, int h, double hfov, double vfov) {
  CameraModel m;
  m.intrinsics = PinholeIntrinsics::FromFov(w, h, hfov, vfov);
  return m;
}

double TofSigma(const TofNoise& n, double z, double cos_inc) {
  const double max_theta = n.max_theta_deg * kPi / 180.0;
  const double theta = std::min(std::acos(std::clamp(cos_inc, 0.0, 1.0)), max_theta);
  const double dz = z - n.z0_m;
  return n.sigma0_m + n.sigma2_per_m * dz * dz +
         n.sigma_theta_m * theta * theta / ((kPi / 2 - theta) * (kPi / 2 - theta));
}

// sigma(z, theta) with the angle term tabulated over cos(theta) (acos per pixel is too slow for 120
// fps).
struct TofSigmaTable {
  static constexpr int kBins = 1024;
  float angle[kBins + 1];
  explicit TofSigmaTable(const TofNoise& n) {
    for (int b = 0; b <= kBins; ++b)
      angle[b] = static_cast<float>(TofSigma(n, n.z0_m, double(b) / kBins) - n.sigma0_m);
  }
  float operator()(const TofNoise& n, float z, float c) const {
    const float f = std::clamp(c, 0.0f, 1.0f) * kBins;
    const int b = std::min(kBins - 1, static_cast<int>(f));
    const float a = angle[b] + (angle[b + 1] - angle[b]) * (f - static_cast<float>(b));
    const float dz = z - static_cast<float>(n.z0_m);
    return static_cast<float>(n.sigma0_m) + static_cast<float>(n.sigma2_per_m) * dz * dz + a;
  }
};

void ApplyTof(const SensorProfile& p, const DepthView& clean, bool noise, std::uint64_t key,
              const Parallel& pool, DepthImage& out) {
  const TofSigmaTable sigma(p.tof);
  const int w = clean.depth.width(), h = clean.depth.height();
  const TofNoise& n = p.tof;
  const float units = p.depth_units_per_m;
  const auto zmin = static_cast<float>(p.min_depth_m), zmax = static_cast<float>(p.max_depth_m);
  const float cos_grazing = static_cast<float>(std::cos(n.grazing_deg * kPi / 180.0));
  const float cos_88 = static_cast<float>(std::cos(88.0 * kPi / 180.0));
  // Parameters as local floats: the compiler cannot keep struct fields in registers across the
  // stores to `out`.
  const auto dark_albedo = static_cast<float>(n.dark_albedo),
             dark_dropout = static_cast<float>(n.dark_dropout);
  const auto flying_jump = static_cast<float>(n.flying_jump_m),
             flying_prob = static_cast<float>(n.flying_prob);
  const float* const clean_z = clean.depth.data();
  const float* const clean_cos = clean.cos_incidence.data();
  const float* const clean_albedo = clean.albedo.data();
  std::uint16_t* const raw_out = out.raw.data();
  pool.For(0, h, 8, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < w; ++x) {
        const std::size_t i =
            static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x);
        float z = clean_z[i];
        std::uint16_t& raw = raw_out[i];
        if (!(z > 0)) {
          raw = 0;
          continue;
        }
        if (noise) {
          const std::uint64_t h1 = Mix64(key ^ (static_cast<std::uint64_t>(i) << 1));
          const auto h2 = [h1] {
            return Mix64(h1 ^ 0xA5A5A5A5ull);
          };  // only where a branch below needs it
          const float c = clean_cos[i];
          // Dropouts: grazing incidence (too little light comes back), dark surfaces.
          if (c < cos_grazing) {
            const float g = std::min(1.0f, (cos_grazing - c) / (cos_grazing - cos_88));
            if (Uniform01(h2()) < g * g) {
              raw = 0;
              continue;
            }
          }
          const float a = clean_albedo[i];
          if (a < dark_albedo && Uniform01(h2() << 24) < dark_dropout * (1.0f - a / dark_albedo)) {
            raw = 0;
            continue;
          }
          // Flying pixels: a pixel straddling a depth edge integrates both surfaces (mixed pixel).
          float other = z, jump = 0.0f;
          const float* zp = clean_z + i;
          const auto consider = [&](float zn) {
            if (zn > 0 && std::abs(zn - z) > jump) {
              jump = std::abs(zn - z);
              other = zn;
            }
          };
          if (x > 0) consider(zp[-1]);
          if (x + 1 < w) consider(zp[1]);
          if (y > 0) consider(zp[-w]);
          if (y + 1 < h) consider(zp[w]);
          const float edge = std::max(flying_jump, 0.03f * z);
          if (jump > edge && Uniform01(h2()) < flying_prob) {
            z = z + (other - z) * Uniform01(h1);
          } else {
            z += sigma(n, z, c) * Gauss(h1);
          }
        }
        if (z < zmin || z > zmax) {
          raw = 0;
          continue;
        }
        raw = static_cast<std::uint16_t>(
            std::min(65535.0f, z * units + 0.5f));  // z > 0: truncation rounds
      }
    }
  });
}

void ApplyStereo(const SensorProfile& p, const DepthView& clean, bool noise, std::uint64_t key,
                 const Parallel& pool, NoiseScratch& scratch, DepthImage& out) {
  const int w = clean.depth.width(), h = clean.depth.height();
  const StereoNoise& n = p.stereo;
  const auto fb = static_cast<float>(p.depth_camera.intrinsics.fx * n.baseline_m);
  const float units = p.depth_units_per_m;
  const auto zmin = static_cast<float>(p.min_depth_m), zmax = static_cast<float>(p.max_depth_m);
  const auto sub = static_cast<float>(n.subpixel);
  scratch.rows.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 2);
  pool.For(0, h, 8, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      const std::size_t row = static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
      float* disp = scratch.rows.data() + 2 * row;
      float* right = disp + w;
      std::fill_n(right, w, 0.0f);
      for (int x = 0; x < w; ++x) {
        const float z = clean.depth.data()[row + static_cast<std::size_t>(x)];
        disp[x] = z > 0 ? fb / z : 0.0f;
        // The second view at +baseline sees this point at column x - d; keep the nearest (largest
        // d) there.
        const int ur = FastFloor(static_cast<float>(x) - disp[x] + 0.5f);
        if (disp[x] > 0 && ur >= 0 && ur < w) right[ur] = std::max(right[ur], disp[x]);
      }
      for (int x = 0; x < w; ++x) {
        const std::size_t i = row + static_cast<std::size_t>(x);
        std::uint16_t& raw = out.raw.data()[i];
        float d = disp[x];
        if (!(d > 0)) {
          raw = 0;
          continue;
        }
        if (noise && n.shadows) {
          const int ur = FastFloor(static_cast<float>(x) - d + 0.5f);
          if (ur < 0 ||
              d < right[ur] - 0.5f) {  // outside the second view, or hidden from it: a shadow
            raw = 0;
            continue;
          }
        }
        if (noise) {
          const std::uint64_t h1 = Mix64(key ^ (static_cast<std::uint64_t>(i) << 1));
          const std::uint64_t h2 = Mix64(h1 ^ 0x5A5A5A5Aull);
          d += static_cast<float>(n.sigma_disparity_px) * Gauss(h1);
          if (Uniform01(h2) < n.speckle_prob) {
            const float mag =
                1.0f + static_cast<float>(n.speckle_max_px - 1.0) * Uniform01(h2 << 24);
            d += (h2 & 1) ? mag : -mag;
          }
          d = static_cast<float>(FastFloor(d * sub + 0.5f)) / sub;
        }
        if (!(d > 0)) {
          raw = 0;
          continue;
        }
        const float z = noise ? fb / d : clean.depth.data()[i];
        if (z < zmin || z > zmax) {
          raw = 0;
          continue;
        }
        raw = static_cast<std::uint16_t>(
            std::min(65535.0f, z * units + 0.5f));  // z > 0: truncation rounds
      }
    }
  });
}

}  // namespace

Expected<SensorProfile> GetSensorProfile(std::string_view name) {
  SensorProfile p;
  p.name = std::string(name);
  if (name == "kinect-v2") {
    // Depth: 512 x 424, 70.6 x 60 degrees, 0.5-4.5 m; a typical factory IR lens distortion. Colour:
    // 1920 x 1080, 84.1 x 53.8 degrees, 52 mm to the side of the depth camera.
    p.technology = DepthTechnology::kTimeOfFlight;
    p.depth_camera = Pinhole(512, 424, 70.6, 60.0);
    p.depth_camera.distortion.k1 = 0.09;
    p.depth_camera.distortion.k2 = -0.26;
    p.depth_camera.distortion.k3 = 0.08;
    p.color_camera = Pinhole(1920, 1080, 84.1, 53.8);
    p.T_color_depth =
        Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.052, 0.0, 0.0));
    p.min_depth_m = 0.5;
    p.max_depth_m = 4.5;
  } else if (name == "kinect-v1") {
    // Structured light: projector 75 mm from the IR camera (Khoshelham & Elberink 2012: sigma ~ 1.5
    // mm at 1 m, ~4 cm at 5 m; disparity in 1/8 pixel).
    p.technology = DepthTechnology::kTriangulation;
    p.depth_camera = Pinhole(640, 480, 58.5, 45.6);
    p.color_camera = Pinhole(640, 480, 62.0, 48.6);
    p.T_color_depth =
        Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.025, 0.0, 0.0));
    p.stereo = {0.075, 0.07, 8.0, 0.0005, 3.0, true};
    p.min_depth_m = 0.4;
    p.max_depth_m = 4.0;
  } else if (name == "realsense-d435") {
    // Active stereo, 50 mm baseline, 848 x 480 at 87 x 58 degrees; colour 640 x 480 at 69 x 42
    // degrees.
    p.technology = DepthTechnology::kTriangulation;
    p.depth_camera = Pinhole(848, 480, 87.0, 58.0);
    p.color_camera = Pinhole(640, 480, 69.0, 42.0);
    p.T_color_depth =
        Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.015, 0.0, 0.0));
    p.stereo = {0.050, 0.08, 32.0, 0.001, 4.0, true};
    p.min_depth_m = 0.2;
    p.max_depth_m = 10.0;
  } else if (name == "zed-mini") {
    // Passive stereo, 63 mm baseline, 1280 x 720 at 90 x 60 degrees; depth is registered to the
    // left colour image.
    p.technology = DepthTechnology::kTriangulation;
    p.depth_camera = Pinhole(1280, 720, 90.0, 60.0);
    p.color_camera = p.depth_camera;
    p.stereo = {0.063, 0.10, 16.0, 0.002, 4.0, true};
    p.min_depth_m = 0.1;
    p.max_depth_m = 15.0;
  } else {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format(
            "sensor profile '{}' is not one of kinect-v2, kinect-v1, realsense-d435, zed-mini",
            name));
  }
  return p;
}

std::vector<std::string> SensorProfileNames() {
  return {"kinect-v2", "kinect-v1", "realsense-d435", "zed-mini"};
}

double AxialSigmaM(const SensorProfile& p, double z, double cos_inc) {
  const double q_raw = 1.0 / p.depth_units_per_m;
  double var = 0;
  if (p.technology == DepthTechnology::kTimeOfFlight) {
    const double s = TofSigma(p.tof, z, cos_inc);
    var = s * s;
  } else {
    const double fb = p.depth_camera.intrinsics.fx * p.stereo.baseline_m;
    const double q = 1.0 / p.stereo.subpixel;
    const double sd2 = p.stereo.sigma_disparity_px * p.stereo.sigma_disparity_px + q * q / 12.0;
    const double s = z * z / fb;  // dz/dd
    var = s * s * sd2;
  }
  return std::sqrt(var + q_raw * q_raw / 12.0);
}

void ApplyDepthNoise(const SensorProfile& profile, const DepthView& clean, bool noise,
                     std::uint64_t key, const Parallel& pool, NoiseScratch& scratch,
                     DepthImage& out) {
  out.raw.Resize(clean.depth.width(), clean.depth.height());
  out.units_per_m = profile.depth_units_per_m;
  if (profile.technology == DepthTechnology::kTimeOfFlight) {
    ApplyTof(profile, clean, noise, key, pool, out);
  } else {
    ApplyStereo(profile, clean, noise, key, pool, scratch, out);
  }
}

}  // namespace telemesh::sim
