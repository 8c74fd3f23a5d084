// What sources yield: RGB-D frames from the sensors of a rig, and the rig's calibration.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh {

// One depth camera with its colour camera. On sensors whose colour is registered to depth (or
// absent), color_camera equals depth_camera and T_color_depth is the identity.
struct SensorCalibration {
  std::string name;  // unique within the rig ("cam0", a serial number, ...)
  CameraModel depth_camera;
  CameraModel color_camera;
  Transform3d T_rig_depth;            // depth camera -> rig (world for a fixed rig)
  Transform3d T_color_depth;          // depth camera -> colour camera (depth-to-colour extrinsics)
  float depth_units_per_m = 1000.0f;  // scale of the sensor's raw 16-bit depth
  double min_depth_m = 0.0;           // working range of the sensor; 0 = unknown
  double max_depth_m = 0.0;

  // Colour is registered to depth: the same intrinsics, size and distortion, identity extrinsics.
  bool ColorRegistered() const;
};

struct Rig {
  std::vector<SensorCalibration> sensors;
  // IMU -> rig, when the rig carries an IMU whose samples come in FrameSet::imu.
  std::optional<Transform3d> T_rig_imu;

  std::size_t size() const { return sensors.size(); }
  // The index of the sensor called `name`, or kNotFound naming it.
  Expected<std::size_t> Find(const std::string& name) const;
  // At least one sensor, unique names, valid intrinsics, finite extrinsics, positive depth scale;
  // the error names the sensor and field ("sensors[1] (cam1): depth_camera: fx: -3 is not a
  // positive focal length").
  Status Validate() const;
};

// One capture of one sensor. `depth` is in the sensor's depth camera; `color` in its colour camera
// (may be empty); `mask` (may be empty) is aligned with depth: 0 background, other values
// foreground labels.
struct RGBDFrame {
  std::uint32_t sensor_id = 0;  // index into Rig::sensors
  std::int64_t t_capture_ns = 0;
  DepthImage depth;
  ColorImage color;
  MaskImage mask;
};

// One inertial sample, in the IMU frame (Rig::T_rig_imu).
struct ImuSample {
  std::int64_t t_ns = 0;                            // the clock of FrameSet::t_ns
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  // specific force, m/s^2 (at rest: 9.81 upwards)
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   // angular rate, rad/s
};

// The frames of all sensors that belong to one instant.
struct FrameSet {
  std::int64_t index = 0;  // position in the stream, from 0
  std::int64_t t_ns = 0;
  std::vector<RGBDFrame> frames;
  // Ground-truth pose of the rig in the world, when the source knows it (datasets with poses, the
  // simulator).
  std::optional<Transform3d> T_world_rig_gt;
  // IMU samples since the previous set (t_ns in (previous set's t_ns, t_ns]), oldest first; empty
  // when the source has no IMU.
  std::vector<ImuSample> imu;
};

// Anything that yields frame sets: dataset readers, recordings, live devices, the simulator. The
// pipeline cannot tell them apart. Virtual per frame set, never per pixel. Thread-safety: one
// caller at a time.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual const Rig& rig() const = 0;
  // Fills `out` with the next frame set, reusing its buffers. Returns false at the end of the
  // stream.
  virtual Expected<bool> Next(FrameSet& out) = 0;
  // Number of frame sets, or -1 when unknown (live sources).
  virtual std::int64_t size() const { return -1; }
  // One line for logs: format and location ("rig folder /data/x, 2 sensors").
  virtual std::string Describe() const = 0;
};

}  // namespace telemesh
