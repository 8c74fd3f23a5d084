// The virtual studio: scene + rig + sensor profile, rendering frame sets with their ground truth.
// The one object that `telemesh simulate`, the sim:// live source and the benchmarks share.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/sim/render.hpp"
#include "telemesh/sim/scene.hpp"
#include "telemesh/sim/sensor.hpp"

namespace telemesh::sim {

// native: each sensor's own colour camera and extrinsics; registered: colour rendered in the depth
// camera (what SDK registration gives); none: depth only.
enum class ColorMode : std::uint8_t { kNative, kRegistered, kNone };
Expected<ColorMode> ParseColorMode(std::string_view name);

struct StudioConfig {
  std::string rig = "front-back";  // a preset (front-back, ring3, ring4, desk) or a rig.json path
  std::string profile =
      "kinect-v2";  // sensor profile (noise model, ranges; intrinsics unless a rig file says)
  Motion motion = Motion::kWave;
  int people = 1;          // 0 (an empty studio: background, calibration ball), 1 or 2
  double height_m = 1.75;  // the first person's height
  std::uint64_t seed = 1;
  bool noise = true;       // false: exact depth, only range gating and quantization
  bool distortion = true;  // the profile's depth lens distortion (presets only)
  ColorMode color = ColorMode::kNative;
  // Native colour: the colour cameras' pixels per side times this, in (0, 1] (the same view, fewer
  // pixels: the live demo renders half-size colour, which its texture resolves anyway).
  double color_scale = 1.0;
  double fps = 30.0;
  double jitter_ms = 0.0;        // capture time jitter, uniform in +-jitter per frame and camera
  double offset_ms = 0.0;        // camera i captures i * offset later than camera 0
  double perturb_rot_deg = 0.0;  // error of the believed (written) extrinsics
  double perturb_trans_m = 0.0;
  double body_voxel_m = 0.01;
  bool room = true;
  double ball_radius_m = 0.0;  // > 0: a calibration ball moves through the volume (sim/scene.hpp)
};

// Ground truth of one frame set (reused between frames).
struct StudioTruth {
  std::vector<DepthView>
      views;  // per camera: noise-free depth, labels, incidence, albedo at its capture time
  std::vector<Transform3d> T_world_depth;  // true poses
};

class Studio {
 public:
  // Builds the scene (meshing the bodies: ~0.1 s), the rig and every renderer. kInvalidArgument for
  // a bad preset, profile, rig file or value, naming it.
  static Expected<std::unique_ptr<Studio>> Create(const StudioConfig& config, const Parallel& pool);

  const StudioConfig& config() const { return config_; }
  const SensorProfile& profile() const { return profile_; }
  // The rig as a user would believe it (perturbed if asked): what rig.json says.
  const Rig& rig() const { return believed_rig_; }
  // The rig the images were rendered with.
  const Rig& true_rig() const { return true_rig_; }
  // The scene; after Render its people are posed at the frame set's nominal time.
  const StudioScene& scene() const { return scene_; }

  // Nominal time of frame set `index` and the capture time of camera `camera` in it (offset and
  // jitter).
  std::int64_t FrameTimeNs(std::int64_t index) const;
  std::int64_t CaptureTimeNs(std::int64_t index, std::uint32_t camera) const;

  // Renders frame set `index` into `out` (buffers reused): noisy depth, colour, mask (person id +
  // 1, 0 background). If `truth` is given it receives the noise-free views. Deterministic in
  // (config, index).
  Status Render(std::int64_t index, const Parallel& pool, FrameSet& out,
                StudioTruth* truth = nullptr);

 private:
  Studio() = default;
  StudioConfig config_;
  SensorProfile profile_;
  Rig true_rig_, believed_rig_;
  StudioScene scene_;
  Lighting lighting_;
  std::vector<ViewRenderer> depth_renderers_, color_renderers_;
  StudioTruth scratch_truth_;
  NoiseScratch noise_scratch_;
};

}  // namespace telemesh::sim
