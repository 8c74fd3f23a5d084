// RGB-D sensor profiles of the simulator and their depth noise models (docs/simulator.md gives
// every parameter and where it comes from).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/sim/render.hpp"

namespace telemesh::sim {

enum class DepthTechnology : std::uint8_t {
  kTimeOfFlight,   // Kinect v2: noise along the ray, mixed (flying) pixels at edges, dropouts on
                   // dark/grazing surfaces
  kTriangulation,  // structured light (Kinect v1) and stereo (RealSense, ZED): noise in disparity,
                   // shadows, speckle
};

// Time-of-flight: sigma(z, theta) = sigma0 + sigma2 (z - z0)^2 + sigma_theta theta^2 / (pi/2 -
// theta)^2 (the form of Nguyen, Izadi & Lovell 2012), theta the incidence angle, clamped at
// max_theta_deg.
struct TofNoise {
  double sigma0_m = 0.0010;
  double sigma2_per_m = 0.0008;  // metres of sigma per m^2 of (z - z0)^2
  double z0_m = 0.4;
  double sigma_theta_m = 0.0001;
  double max_theta_deg = 80.0;
  double flying_jump_m =
      0.04;  // a neighbour this much farther/nearer (or 3 % of z) makes a depth edge
  double flying_prob = 0.6;   // chance that an edge pixel returns a mix of both surfaces
  double dark_albedo = 0.12;  // below this albedo returns get lost...
  double dark_dropout = 0.6;  // ...with up to this probability (at albedo 0)
  double grazing_deg =
      72.0;  // beyond this incidence dropouts rise quadratically to 1 at 88 degrees
};

// Triangulation: disparity d = f b / z gets Gaussian noise sigma_d, is quantized to 1/subpixel, and
// maps back: sigma_z ~= z^2 sigma_d / (f b). Surfaces the second view (camera or projector, at
// +baseline along x) cannot see are shadows (no depth); speckle replaces a few disparities by
// mismatches.
struct StereoNoise {
  double baseline_m = 0.05;
  double sigma_disparity_px = 0.08;
  double subpixel = 32.0;       // disparity steps per pixel
  double speckle_prob = 0.001;  // per pixel
  double speckle_max_px = 4.0;  // mismatch offset, uniform in +-[1, max]
  bool shadows = true;
};

struct SensorProfile {
  std::string name;
  DepthTechnology technology = DepthTechnology::kTimeOfFlight;
  CameraModel depth_camera;
  CameraModel color_camera;
  Transform3d T_color_depth;  // depth camera -> colour camera
  float depth_units_per_m = 1000.0f;
  double min_depth_m = 0.5, max_depth_m = 4.5;
  TofNoise tof;
  StereoNoise stereo;
  double color_noise_dn = 1.5;  // colour sensor noise, grey levels (luminance)
  double fps = 30.0;
};

// "kinect-v2", "kinect-v1", "realsense-d435", "zed-mini"; kInvalidArgument naming the choices
// otherwise.
Expected<SensorProfile> GetSensorProfile(std::string_view name);
std::vector<std::string> SensorProfileNames();

// The standard deviation of a depth measurement at depth z (metres) with |cos(incidence)| =
// cos_incidence that the profile's model promises, including the quantization of disparity and of
// the 16-bit raw depth (each uniform: step^2 / 12). Speckle, flying pixels and dropouts are not
// part of it (they are outliers).
double AxialSigmaM(const SensorProfile& profile, double z_m, double cos_incidence);

// Scratch buffers of ApplyDepthNoise, reused between frames.
struct NoiseScratch {
  std::vector<float> rows;
};

// Turns a noise-free view into the sensor's raw depth (out.raw resized, out.units_per_m set): range
// gating, the profile's noise model, quantization. `noise` false keeps only gating and
// quantization. Each pixel's draws hash `key` with the pixel index, so the result does not depend
// on the thread count.
void ApplyDepthNoise(const SensorProfile& profile, const DepthView& clean, bool noise,
                     std::uint64_t key, const Parallel& pool, NoiseScratch& scratch,
                     DepthImage& out);

}  // namespace telemesh::sim
