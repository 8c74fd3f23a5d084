#include "telemesh/sim/studio.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "telemesh/io/rig_json.hpp"
#include "telemesh/sim/random.hpp"
#include "telemesh/sim/rig_preset.hpp"

namespace telemesh::sim {

namespace {
// Stream ids of the random draws (StreamKey), one per purpose so that they never correlate.
constexpr std::uint32_t kStreamDepth = 1, kStreamColor = 2, kStreamJitter = 3, kStreamPerturb = 4;

// The same camera with `scale` times the pixels per side (sizes rounded): pixel centres at
// integers, so pixel (i, j) of the scaled image covers the same part of the view as the pixels it
// replaces (cx' + 0.5 = (cx + 0.5) * s). Distortion acts on normalized coordinates and is
// unchanged.
PinholeIntrinsics ScaleIntrinsics(const PinholeIntrinsics& k, double scale) {
  PinholeIntrinsics out = k;
  out.width = std::max(1, static_cast<int>(std::lround(k.width * scale)));
  out.height = std::max(1, static_cast<int>(std::lround(k.height * scale)));
  const double sx = static_cast<double>(out.width) / k.width;
  const double sy = static_cast<double>(out.height) / k.height;
  out.fx = k.fx * sx;
  out.fy = k.fy * sy;
  out.cx = (k.cx + 0.5) * sx - 0.5;
  out.cy = (k.cy + 0.5) * sy - 0.5;
  return out;
}
}  // namespace

Expected<ColorMode> ParseColorMode(std::string_view name) {
  if (name == "native") return ColorMode::kNative;
  if (name == "registered") return ColorMode::kRegistered;
  if (name == "none") return ColorMode::kNone;
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("colour mode '{}' is not native, registered or none", name));
}

Expected<std::unique_ptr<Studio>> Studio::Create(const StudioConfig& config, const Parallel& pool) {
  if (!(config.fps > 0 && config.fps <= 1000)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fps {} is outside (0, 1000]", config.fps));
  }
  if (!(config.jitter_ms >= 0) || !(config.perturb_rot_deg >= 0) ||
      !(config.perturb_trans_m >= 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "jitter and perturbations must be >= 0");
  }
  if (!(config.color_scale > 0 && config.color_scale <= 1)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("color_scale {} is outside (0, 1]", config.color_scale));
  }
  if (config.color_scale != 1 && config.color != ColorMode::kNative) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("color_scale {} needs native colour (registered colour has the "
                                 "depth camera's size)",
                                 config.color_scale));
  }
  std::unique_ptr<Studio> s(new Studio());
  s->config_ = config;
  TELEMESH_ASSIGN_OR_RETURN(s->profile_, GetSensorProfile(config.profile));
  if (!config.distortion) s->profile_.depth_camera.distortion = Distortion{};
  const bool registered = config.color == ColorMode::kRegistered;
  if (IsRigPreset(config.rig)) {
    TELEMESH_ASSIGN_OR_RETURN(std::vector<Transform3d> poses, RigPresetPoses(config.rig));
    s->true_rig_ = MakeRig(s->profile_, poses, registered);
  } else {
    auto rig = io::ReadRigJson(config.rig);
    if (!rig) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format(
              "rig '{}' is not a preset (front-back, ring3, ring4, desk) and not a readable "
              "rig.json: {}",
              config.rig, rig.error().message));
    }
    s->true_rig_ = std::move(*rig);
    if (s->true_rig_.size() > 8) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("{}: {} sensors; the studio renders 1 to 8", config.rig,
                                   s->true_rig_.size()));
    }
    for (SensorCalibration& c : s->true_rig_.sensors) {
      if (registered) {
        c.color_camera = c.depth_camera;
        c.T_color_depth = Transform3d::Identity();
      }
      if (c.min_depth_m <= 0) c.min_depth_m = s->profile_.min_depth_m;
      if (c.max_depth_m <= 0) c.max_depth_m = s->profile_.max_depth_m;
    }
  }
  if (config.color_scale != 1) {
    for (SensorCalibration& c : s->true_rig_.sensors) {
      c.color_camera.intrinsics = ScaleIntrinsics(c.color_camera.intrinsics, config.color_scale);
    }
  }
  TELEMESH_RETURN_IF_ERROR(s->true_rig_.Validate());
  s->believed_rig_ = config.perturb_rot_deg > 0 || config.perturb_trans_m > 0
                         ? PerturbRig(s->true_rig_, config.perturb_rot_deg, config.perturb_trans_m,
                                      StreamKey(config.seed, -1, 0, kStreamPerturb))
                         : s->true_rig_;
  StudioSceneConfig sc;
  sc.people = config.people;
  sc.motion = config.motion;
  sc.height_m = config.height_m;
  sc.body_voxel_m = config.body_voxel_m;
  sc.room = config.room;
  sc.ball_radius_m = config.ball_radius_m;
  TELEMESH_ASSIGN_OR_RETURN(s->scene_, BuildStudioScene(sc, pool));
  const std::size_t n = s->true_rig_.size();
  s->depth_renderers_.resize(n);
  s->color_renderers_.resize(n);
  s->scratch_truth_.views.resize(n);
  return s;
}

std::int64_t Studio::FrameTimeNs(std::int64_t index) const {
  return static_cast<std::int64_t>(std::llround(static_cast<double>(index) * 1e9 / config_.fps));
}

std::int64_t Studio::CaptureTimeNs(std::int64_t index, std::uint32_t camera) const {
  double t = static_cast<double>(FrameTimeNs(index)) + config_.offset_ms * 1e6 * camera;
  if (config_.jitter_ms > 0) {
    const float u = Uniform01(Mix64(StreamKey(config_.seed, index, camera, kStreamJitter)));
    t += (2.0 * u - 1.0) * config_.jitter_ms * 1e6;
  }
  t = std::max(t, 0.0);  // nothing is captured before the stream starts
  return static_cast<std::int64_t>(std::llround(t));
}

Status Studio::Render(std::int64_t index, const Parallel& pool, FrameSet& out, StudioTruth* truth) {
  if (index < 0)
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("frame index {} < 0", index));
  StudioTruth& gt = truth ? *truth : scratch_truth_;
  const std::size_t n = true_rig_.size();
  gt.views.resize(n);
  gt.T_world_depth.resize(n);
  out.index = index;
  out.t_ns = FrameTimeNs(index);
  out.T_world_rig_gt = Transform3d::Identity();
  out.frames.resize(n);
  for (std::size_t c = 0; c < n; ++c) {
    const SensorCalibration& cal = true_rig_.sensors[c];
    const auto cam = static_cast<std::uint32_t>(c);
    const std::int64_t t_ns = CaptureTimeNs(index, cam);
    PoseStudio(scene_, static_cast<double>(t_ns) * 1e-9, pool);
    gt.T_world_depth[c] = cal.T_rig_depth;
    DepthView& view = gt.views[c];
    depth_renderers_[c].RenderDepth(scene_.geometry, cal.depth_camera, cal.T_rig_depth, pool, view);
    RGBDFrame& f = out.frames[c];
    f.sensor_id = cam;
    f.t_capture_ns = t_ns;
    SensorProfile p = profile_;
    p.depth_camera = cal.depth_camera;
    p.depth_units_per_m = cal.depth_units_per_m;
    p.min_depth_m = cal.min_depth_m;
    p.max_depth_m = cal.max_depth_m;
    ApplyDepthNoise(p, view, config_.noise, StreamKey(config_.seed, index, cam, kStreamDepth), pool,
                    noise_scratch_, f.depth);
    f.mask.Resize(view.labels.width(), view.labels.height());
    for (std::size_t i = 0; i < view.labels.size(); ++i) {
      const std::uint8_t l = view.labels.data()[i];
      f.mask.data()[i] = l == kBodyIndexNone ? 0 : static_cast<std::uint8_t>(l + 1);
    }
    if (config_.color == ColorMode::kNone) {
      f.color = ColorImage();
    } else if (config_.color == ColorMode::kRegistered && cal.T_color_depth.t.isZero() &&
               cal.T_color_depth.R.isIdentity()) {
      const float noise_dn = config_.noise ? static_cast<float>(profile_.color_noise_dn) : 0.0f;
      depth_renderers_[c].ShadeColor(scene_.geometry, lighting_, noise_dn,
                                     StreamKey(config_.seed, index, cam, kStreamColor), pool,
                                     f.color);
    } else {
      const Transform3d T_world_color = cal.T_rig_depth * cal.T_color_depth.Inverse();
      const float noise_dn = config_.noise ? static_cast<float>(profile_.color_noise_dn) : 0.0f;
      color_renderers_[c].RenderColor(scene_.geometry, cal.color_camera, T_world_color, lighting_,
                                      noise_dn, StreamKey(config_.seed, index, cam, kStreamColor),
                                      pool, f.color);
    }
  }
  PoseStudio(scene_, static_cast<double>(out.t_ns) * 1e-9, pool);
  return {};
}

}  // namespace telemesh::sim
