// Robots driving on the terrain's road, each with an HDL-32E Lidar, three 640x480 colour cameras
// (front, left, right) and an IMU-GPS, and the writer of their logs (docs/formats.md, "Fleet
// logs").
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "telemesh/core/bvh.hpp"
#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/io/lidar.hpp"
#include "telemesh/io/trajectory.hpp"
#include "telemesh/sim/lidar.hpp"
#include "telemesh/sim/navigation.hpp"
#include "telemesh/sim/render.hpp"
#include "telemesh/sim/terrain.hpp"

namespace telemesh::sim {

struct FleetConfig {
  int robots = 3;  // 1-16
  double seconds = 60.0;
  std::uint64_t seed = 1;
  double camera_hz = 10.0;  // 0: no camera images
  double speed_mps = 8.0;   // mean driving speed (each robot varies it by +-15 %, smoothly)
  std::string lidar = "hdl-32e";
  LidarNoise lidar_noise;
  // Colour sensor noise of the cameras, the RGB-D profiles' model (SensorProfile::color_noise_dn):
  // zero-mean luminance noise per pixel with this standard deviation in grey levels, fresh per
  // image, drawn from the seed, robot, camera and time. Off: the noise-free rendering.
  bool camera_noise = true;
  double camera_noise_dn = 1.5;  // 0-20
  NavNoise nav;
  TerrainConfig terrain;                                        // its seed is replaced by `seed`
  Eigen::Vector3d origin_lat_lon_alt{48.1372, 11.5755, 519.0};  // of the world (ENU) origin
};

inline constexpr int kFleetCameras = 3;  // front, left, right

// Thread-safety: Scan and RenderCamera reuse buffers of the object (one call at a time); they
// parallelize internally on `pool`. PoseAt and ImuTruth are const and may be called from any
// thread.
class Fleet {
 public:
  static Expected<std::unique_ptr<Fleet>> Create(const FleetConfig& config, const Parallel& pool);

  // base_link of robot k in the world (ENU) at time t: on the road's right lane, x forward, z up.
  // Smooth in t.
  Transform3d PoseAt(int robot, double t_s) const;
  // The true specific force and angular rate in base_link at time t (from the pose's derivatives).
  void ImuTruth(int robot, double t_s, Eigen::Vector3d& accel, Eigen::Vector3d& gyro) const;

  // Lidar revolution `index` of robot k (starting at index / rate); see CastRevolution.
  void Scan(int robot, std::int64_t index, const Parallel& pool, io::LidarScan& out,
            LidarTruth* truth = nullptr);
  // Camera `cam` of robot k at time t: shaded colour, sky where nothing is hit, and the sensor
  // noise of config().camera_noise.
  void RenderCamera(int robot, int cam, double t_s, const Parallel& pool, ColorImage& out);

  const FleetConfig& config() const { return config_; }
  const TerrainScene& terrain() const { return terrain_; }
  const LidarModel& lidar() const { return lidar_; }
  const TriangleBvh& bvh() const { return bvh_; }
  const CameraModel& camera() const { return camera_; }
  const Transform3d& T_base_lidar() const { return T_base_lidar_; }
  const Transform3d& T_base_cam(int cam) const {
    return T_base_cam_[static_cast<std::size_t>(cam)];
  }
  static const char* CameraName(int cam);

 private:
  Fleet() = default;
  Eigen::Vector3d PathPoint(int robot, double t_s) const;
  FleetConfig config_;
  TerrainScene terrain_;
  LidarModel lidar_;
  TriangleBvh bvh_;
  CameraModel camera_;
  Transform3d T_base_lidar_;
  std::array<Transform3d, kFleetCameras> T_base_cam_;
  std::vector<double> s0_,
      phase_;  // start (arc length on the centre line) and speed phase per robot
  std::vector<Transform3d> sweep_poses_;
  std::array<ViewRenderer, kFleetCameras> renderers_;
  Lighting lighting_;
};

// Writes `DIR/fleet.json`, `DIR/gt/terrain.ply` on Create, then robot logs step by step (one step =
// one Lidar revolution: the scans, camera images, IMU and GPS samples of that tenth of a second,
// for every robot).
class FleetWriter {
 public:
  static Expected<FleetWriter> Create(const std::filesystem::path& dir, Fleet& fleet);
  FleetWriter(FleetWriter&&) noexcept;
  FleetWriter& operator=(FleetWriter&&) noexcept;
  ~FleetWriter();
  std::int64_t steps() const { return steps_; }
  Status WriteStep(std::int64_t step, const Parallel& pool);
  // Writes the ground-truth trajectories and closes the CSV files.
  Status Close();

 private:
  FleetWriter() = default;
  struct RobotLog;
  Fleet* fleet_ = nullptr;
  std::filesystem::path dir_;
  std::int64_t steps_ = 0;
  std::vector<std::unique_ptr<RobotLog>> robots_;
  io::LidarScan scan_;
  ColorImage image_;
};

// Contact sheet: a top view of the terrain with every robot's path and robot 0's first sweep
// coloured by label, a bird's-eye of that sweep, and robot 0's three camera images at t = 0.
void FleetPreview(Fleet& fleet, const Parallel& pool, ColorImage& out);

// Colour of a TerrainClass label in previews.
Rgb8 TerrainClassColor(std::uint8_t label);

}  // namespace telemesh::sim
