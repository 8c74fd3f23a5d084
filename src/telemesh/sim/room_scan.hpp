// The `room` and `floor` scenes: the studio's furnished room, or a floor of furnished rooms along a
// corridor (floor.hpp), empty and static, seen by one hand-held RGB-D camera (with an IMU) on a
// smooth 6-DoF trajectory with tremor, written as a TUM RGB-D sequence (for scanning: odometry,
// TSDF, meshing).
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/sim/floor.hpp"
#include "telemesh/sim/kinematics.hpp"
#include "telemesh/sim/navigation.hpp"
#include "telemesh/sim/render.hpp"
#include "telemesh/sim/scene.hpp"
#include "telemesh/sim/sensor.hpp"

namespace telemesh::sim {

struct RoomScanConfig {
  std::string profile = "realsense-d435";
  std::uint64_t seed = 1;
  bool noise = true;
  bool distortion = true;  // the profile's depth lens distortion
  double fps = 30.0;
  double tremor_m = 0.003;   // hand tremor: RMS translation...
  double tremor_deg = 0.3;   // ...and rotation, from sinusoids at 1.3-5.3 Hz with seeded phases
  bool floor = false;        // false: the studio room; true: the floor of rooms, `floor_config`
  FloorConfig floor_config;  // its seed is replaced by `seed`
  bool imu = false;          // deliver IMU samples (the camera's; ImuSince)
  ImuNoise imu_noise;        // the fleet's MEMS IMU model (navigation.hpp); off with noise = false
};

class RoomScan {
 public:
  static Expected<std::unique_ptr<RoomScan>> Create(const RoomScanConfig& config,
                                                    const Parallel& pool);

  // The camera's true pose at time t. Room: a loop around the room every 40 s at 1.35-1.55 m
  // height, looking across it; floor: WalkPose. Plus tremor. Smooth (C-infinity) in t.
  Transform3d PoseAt(double t_s) const;
  // The true IMU readings at t, from PoseAt's exact derivatives: specific force (m/s^2, gravity
  // -9.80665 along world z) and angular rate (rad/s), both in the camera frame (the IMU sits at
  // the camera with its axes: T_rig_imu is the identity).
  void ImuTruth(double t_s, Eigen::Vector3d& accel, Eigen::Vector3d& gyro) const;
  // The IMU samples of frame set `index`: those at k / rate with times in (t(index - 1), t(index)]
  // (frame set 0: t <= 0), with the IMU's error processes unless noise is off. Replaces `out`.
  // Sequential calls are cheapest; going back restarts the error processes from sample 0.
  Status ImuSince(std::int64_t index, std::vector<telemesh::ImuSample>& out);
  // Frame `index` (t = index / fps): noisy depth (TUM's 5000 units/m) and registered colour in
  // `out`.
  Status Render(std::int64_t index, const Parallel& pool, RGBDFrame& out, Transform3d& T_world_cam);

  const SensorProfile& profile() const { return profile_; }
  const SceneGeometry& scene() const { return scene_; }
  const RoomScanConfig& config() const { return config_; }
  // The floor's layout and walk (config().floor only; its geometry has moved into scene()).
  const FloorScene& floor() const { return floor_; }
  // How long the trajectory takes before it repeats: 40 s for the room, the walk for the floor.
  double duration_s() const { return config_.floor ? floor_.duration_s : 40.0; }

 private:
  RoomScan() = default;
  template <typename S>
  kin::Pose<S> Trajectory(S t) const;
  RoomScanConfig config_;
  SensorProfile profile_;
  SceneGeometry scene_;
  Lighting lighting_;
  ViewRenderer renderer_;
  DepthView clean_;
  NoiseScratch scratch_;
  double phases_[12] = {};
  FloorScene floor_;
  std::unique_ptr<NavErrors> imu_errors_;
  std::int64_t imu_next_ = 0;  // the next sample imu_errors_ draws
};

// Writes the TUM RGB-D layout: rgb/ and depth/ PNGs named by timestamp, rgb.txt, depth.txt,
// associations.txt, groundtruth.txt (timestamp tx ty tz qx qy qz qw, T_world_cam), plus rig.json
// (the camera), mesh.ply (the scene's exact surface) and, when the scan has an IMU, imu.csv
// (docs/formats.md).
class TumWriter {
 public:
  static Expected<TumWriter> Create(const std::filesystem::path& dir, const RoomScan& scan);
  TumWriter(TumWriter&&) noexcept;
  TumWriter& operator=(TumWriter&&) noexcept;
  ~TumWriter();
  Status Write(double t_s, const RGBDFrame& frame, const Transform3d& T_world_cam,
               std::span<const telemesh::ImuSample> imu = {});
  Status Close();

 private:
  TumWriter() = default;
  std::filesystem::path dir_;
  std::FILE* rgb_ = nullptr;
  std::FILE* depth_ = nullptr;
  std::FILE* assoc_ = nullptr;
  std::FILE* gt_ = nullptr;
  std::FILE* imu_ = nullptr;
};

}  // namespace telemesh::sim
