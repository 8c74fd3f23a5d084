// The `room` scene: the studio's furnished room, empty and static, seen by one hand-held RGB-D
// camera on a smooth 6-DoF trajectory with tremor, written as a TUM RGB-D sequence (for scanning:
// odometry, TSDF, meshing).
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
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
  double tremor_m = 0.003;  // hand tremor: RMS translation...
  double tremor_deg = 0.3;  // ...and rotation, from sinusoids at 1.3-5.3 Hz with seeded phases
};

class RoomScan {
 public:
  static Expected<std::unique_ptr<RoomScan>> Create(const RoomScanConfig& config,
                                                    const Parallel& pool);

  // The camera's true pose at time t: a loop around the room every 40 s at 1.35-1.55 m height,
  // looking across it, plus tremor. Smooth (C-infinity) in t.
  Transform3d PoseAt(double t_s) const;
  // Frame `index` (t = index / fps): noisy depth (TUM's 5000 units/m) and registered colour in
  // `out`.
  Status Render(std::int64_t index, const Parallel& pool, RGBDFrame& out, Transform3d& T_world_cam);

  const SensorProfile& profile() const { return profile_; }
  const SceneGeometry& scene() const { return scene_; }
  const RoomScanConfig& config() const { return config_; }

 private:
  RoomScan() = default;
  RoomScanConfig config_;
  SensorProfile profile_;
  SceneGeometry scene_;
  Lighting lighting_;
  ViewRenderer renderer_;
  DepthView clean_;
  NoiseScratch scratch_;
  double phases_[12] = {};
};

// Writes the TUM RGB-D layout: rgb/ and depth/ PNGs named by timestamp, rgb.txt, depth.txt,
// associations.txt, groundtruth.txt (timestamp tx ty tz qx qy qz qw, T_world_cam), plus rig.json
// (the camera) and mesh.ply (the room's exact surface).
class TumWriter {
 public:
  static Expected<TumWriter> Create(const std::filesystem::path& dir, const RoomScan& scan);
  TumWriter(TumWriter&&) noexcept;
  TumWriter& operator=(TumWriter&&) noexcept;
  ~TumWriter();
  Status Write(double t_s, const RGBDFrame& frame, const Transform3d& T_world_cam);
  Status Close();

 private:
  TumWriter() = default;
  std::filesystem::path dir_;
  std::FILE* rgb_ = nullptr;
  std::FILE* depth_ = nullptr;
  std::FILE* assoc_ = nullptr;
  std::FILE* gt_ = nullptr;
};

}  // namespace telemesh::sim
