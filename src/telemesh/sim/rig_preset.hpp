// Camera rigs of the studio: presets around the subject, rigs from rig.json, and perturbed
// ("believed") copies.
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/sim/sensor.hpp"

namespace telemesh::sim {

// The pose of a camera (OpenCV axes: x right, y down, z forward) at `eye` looking at `target`,
// world z up.
Transform3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target);

// T_world_depth of each camera of a preset, the subject standing at the origin facing -y:
//   front-back: seed 001 — two cameras 2.1 m in front of and behind the subject, 1.1 m high,
//   looking level at it; ring3 / ring4: 3 / 4 cameras evenly on a 2.2 m circle, 1.3 m high, aimed
//   at 0.95 m on the subject's axis; desk: seed 002 — one camera as a webcam on a monitor: 1.15 m
//   in front, 1.6 m high (eye level),
//         aimed at 1.45 m (head to hips in view; ~105K foreground points on a ZED Mini).
// kInvalidArgument naming the presets otherwise.
Expected<std::vector<Transform3d>> RigPresetPoses(std::string_view preset);
bool IsRigPreset(std::string_view name);

// A rig of `profile` cameras at the given poses ("cam0", "cam1", ...). With registered colour the
// colour camera is the depth camera.
Rig MakeRig(const SensorProfile& profile, const std::vector<Transform3d>& T_world_depth,
            bool registered_color);

// A copy of `rig` whose every T_rig_depth is off by a rotation of exactly `rot_deg` about a random
// axis and a translation of exactly `trans_m` in a random direction (drawn from `seed`): what a
// miscalibrated rig believes.
Rig PerturbRig(const Rig& rig, double rot_deg, double trans_m, std::uint64_t seed);

}  // namespace telemesh::sim
