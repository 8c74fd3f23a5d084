#include "telemesh/sim/rig_preset.hpp"

#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/sim/random.hpp"

namespace telemesh::sim {

using Eigen::Vector3d;

Transform3d LookAt(const Vector3d& eye, const Vector3d& target) {
  const Vector3d z = (target - eye).normalized();
  Vector3d x = z.cross(Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Vector3d::UnitX();  // looking straight down or up
  x.normalize();
  const Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  return Transform3d::FromRt(R, eye);
}

bool IsRigPreset(std::string_view name) {
  return name == "front-back" || name == "ring3" || name == "ring4" || name == "desk";
}

Expected<std::vector<Transform3d>> RigPresetPoses(std::string_view preset) {
  std::vector<Transform3d> poses;
  if (preset == "front-back") {
    poses.push_back(LookAt({0, -2.1, 1.1}, {0, 0, 1.1}));
    poses.push_back(LookAt({0, 2.1, 1.1}, {0, 0, 1.1}));
  } else if (preset == "ring3" || preset == "ring4") {
    const int n = preset == "ring3" ? 3 : 4;
    for (int i = 0; i < n; ++i) {
      const double a =
          -std::numbers::pi / 2 + 2 * std::numbers::pi * i / n;  // camera 0 in front (-y)
      poses.push_back(LookAt({2.2 * std::cos(a), 2.2 * std::sin(a), 1.3}, {0, 0, 0.95}));
    }
  } else if (preset == "desk") {
    // A webcam on top of the monitor: at eye level (1.6 m for the 1.75 m subject), 1.15 m in front,
    // tilted 7 degrees down so the frame holds the head with room above it and the body to the
    // hips. The ZED Mini (1280 x 720, 90 x 60 degrees) then sees about 105K foreground points, as
    // in seed 002 Table I (0.8 m and 1.45 m high filled the frame: 214K).
    poses.push_back(LookAt({0, -1.15, 1.6}, {0, 0, 1.45}));
  } else {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format(
            "rig '{}' is neither a preset (front-back, ring3, ring4, desk) nor a rig.json file",
            preset));
  }
  return poses;
}

Rig MakeRig(const SensorProfile& profile, const std::vector<Transform3d>& T_world_depth,
            bool registered_color) {
  Rig rig;
  for (std::size_t i = 0; i < T_world_depth.size(); ++i) {
    SensorCalibration s;
    s.name = fmt::format("cam{}", i);
    s.depth_camera = profile.depth_camera;
    s.color_camera = registered_color ? profile.depth_camera : profile.color_camera;
    s.T_rig_depth = T_world_depth[i];
    s.T_color_depth = registered_color ? Transform3d::Identity() : profile.T_color_depth;
    s.depth_units_per_m = profile.depth_units_per_m;
    s.min_depth_m = profile.min_depth_m;
    s.max_depth_m = profile.max_depth_m;
    rig.sensors.push_back(std::move(s));
  }
  return rig;
}

Rig PerturbRig(const Rig& rig, double rot_deg, double trans_m, std::uint64_t seed) {
  Rig out = rig;
  for (std::size_t i = 0; i < out.sensors.size(); ++i) {
    // Directions uniform on the sphere from hashed uniforms (Marsaglia-free: z uniform, azimuth
    // uniform).
    auto direction = [&](std::uint32_t stream) {
      const std::uint64_t h = Mix64(StreamKey(seed, -1, static_cast<std::uint32_t>(i), stream));
      const double z = 2.0 * Uniform01(h) - 1.0, phi = 2.0 * std::numbers::pi * Uniform01(h << 24);
      const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
      return Vector3d(r * std::cos(phi), r * std::sin(phi), z);
    };
    const Transform3d delta = Transform3d::FromAxisAngle(
        direction(1), rot_deg * std::numbers::pi / 180.0, trans_m * direction(2));
    // Error applied in the camera frame: the believed camera is the true one moved by `delta`.
    out.sensors[i].T_rig_depth = out.sensors[i].T_rig_depth * delta;
  }
  return out;
}

}  // namespace telemesh::sim
