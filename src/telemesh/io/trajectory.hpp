// Camera trajectories: TUM RGB-D (`t tx ty tz qx qy qz qw`), Redwood/Open3D `.log` (`i j n` + 4x4),
// KITTI poses (3x4 row-major per line). All are camera-to-world: each pose is T_world_cam.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::io {

struct TimedPose {
  std::int64_t t_ns = 0;
  Transform3d T_world_cam;
};

// TUM timestamps are seconds with a fraction; they are parsed exactly to nanoseconds. Lines
// starting with '#' are comments. Errors name `source_name`, the line and the value; timestamps
// must not go backwards.
Expected<std::vector<TimedPose>> ParseTumTrajectory(std::string_view text,
                                                    std::string_view source_name);
Expected<std::vector<TimedPose>> ReadTumTrajectory(const std::filesystem::path& path);
// Seconds with 9 decimals and round-trip exact numbers: ParseTumTrajectory(FormatTumTrajectory(p))
// gives back the timestamps exactly and the poses to within the quaternion round trip (~1e-15).
std::string FormatTumTrajectory(const std::vector<TimedPose>& poses);
Status WriteTumTrajectory(const std::filesystem::path& path, const std::vector<TimedPose>& poses);

// "seconds[.fraction]" -> nanoseconds, exactly (no floating point). False on anything else.
bool ParseSecondsToNs(std::string_view text, std::int64_t& ns);

// The pose at `t_ns`, interpolated between its neighbours (linear in translation, slerp in
// rotation); empty when t_ns lies outside the trajectory or the neighbours are more than
// `max_gap_ns` apart. Precondition: `poses` sorted by time.
std::optional<Transform3d> InterpolatePose(const std::vector<TimedPose>& poses, std::int64_t t_ns,
                                           std::int64_t max_gap_ns);

// Redwood/Open3D .log: per entry a line "i j n" and 4 lines of a 4x4 matrix. Rotations are checked
// orthonormal.
struct LogEntry {
  std::int64_t i = 0, j = 0, n = 0;
  Transform3d T;
};
Expected<std::vector<LogEntry>> ParseRedwoodLog(std::string_view text,
                                                std::string_view source_name);
Expected<std::vector<LogEntry>> ReadRedwoodLog(const std::filesystem::path& path);

// KITTI poses: 12 numbers per line (3x4 row-major); '#' comments allowed.
Expected<std::vector<Transform3d>> ParseKittiPoses(std::string_view text,
                                                   std::string_view source_name);

}  // namespace telemesh::io
