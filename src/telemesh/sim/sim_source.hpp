// The studio as a live FrameSource: frames rendered on demand, never written to disk.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/sim/room_scan.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::sim {

// Renders frame sets 0, 1, 2, ... of a Studio (with its true poses in T_world_rig_gt). `pool` is
// borrowed and must outlive the source. Thread-safety: one caller at a time (FrameSource's
// contract).
class SimSource final : public FrameSource {
 public:
  // frames < 0: endless.
  static Expected<std::unique_ptr<SimSource>> Create(const StudioConfig& config,
                                                     std::int64_t frames, const Parallel& pool);
  const Rig& rig() const override { return studio_->rig(); }
  Expected<bool> Next(FrameSet& out) override;
  std::int64_t size() const override { return frames_; }
  std::string Describe() const override;
  const Studio& studio() const { return *studio_; }

 private:
  SimSource() = default;
  std::unique_ptr<Studio> studio_;
  std::int64_t frames_ = -1;
  std::int64_t next_ = 0;
  const Parallel* pool_ = nullptr;
};

// The room or floor scene as a live source: one hand-held camera (rig of one sensor at the rig
// origin, colour registered); each frame set carries the camera's true pose in T_world_rig_gt and,
// with config.imu, the IMU samples since the previous set (rig().T_rig_imu: identity). `pool` is
// borrowed.
class RoomSource final : public FrameSource {
 public:
  static Expected<std::unique_ptr<RoomSource>> Create(const RoomScanConfig& config,
                                                      std::int64_t frames, const Parallel& pool);
  const Rig& rig() const override { return rig_; }
  Expected<bool> Next(FrameSet& out) override;
  std::int64_t size() const override { return frames_; }
  std::string Describe() const override;

 private:
  RoomSource() = default;
  std::unique_ptr<RoomScan> scan_;
  Rig rig_;
  std::int64_t frames_ = -1;
  std::int64_t next_ = 0;
  const Parallel* pool_ = nullptr;
};

// The live demo's studio: two Kinect v2 front and back, a waving person, colour rendered at half
// its native size (960x540, what the streamed textures use) and the person meshed at 1.5 cm (less
// than half the triangles, still finer than the depth's 5 mm pixels are sharp at 2 m), so that the
// simulator keeps up with 30 fps beside the pipeline and a viewer.
inline constexpr std::string_view kDemoStudioUrl =
    "sim://studio?rig=front-back&motion=wave&profile=kinect-v2&color_scale=0.5&body_voxel=0.015";

// Parses "sim://studio?rig=front-back&motion=wave&profile=kinect-v2&seed=1" into a config. Keys:
// rig, profile, motion, seed, people, height, noise (0/1), distortion (0/1), color
// (native/registered/none), color_scale (native colour's size, in (0, 1]), fps, jitter_ms,
// offset_ms, perturb_rot_deg, perturb_trans_m, frames (into *frames; -1 = endless when absent).
// Errors name the key and value.
Expected<StudioConfig> ParseSimUrl(std::string_view url, std::int64_t* frames = nullptr);

// sim://studio?... (ParseSimUrl + SimSource::Create), or sim://room?profile=realsense-d435&seed=1
// (keys: profile, seed, noise, distortion, fps, frames, imu (0/1), imu_hz) or
// sim://floor?area=200&profile=...&seed=1&imu=1 (the same keys and area, m^2) as a RoomSource.
Expected<std::unique_ptr<FrameSource>> OpenSimSource(std::string_view url, const Parallel& pool);

// The query parsing every sim:// scene shares (the fleet's robot sources too): "k1=v1&k2=v2" calls
// on_item(key, value) per pair and stops at its first error; numbers and 0/1 switches are checked,
// with errors naming the key and value.
using SimUrlItemFn = std::function<Status(std::string_view key, std::string_view value)>;
Status ForEachSimUrlItem(std::string_view query, const SimUrlItemFn& on_item);
Expected<double> ParseSimUrlNumber(std::string_view key, std::string_view value);
Expected<bool> ParseSimUrlBool(std::string_view key, std::string_view value);

}  // namespace telemesh::sim
