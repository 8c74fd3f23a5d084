#include "telemesh/pipeline/capture.hpp"

#include <chrono>

namespace telemesh::pipeline {
namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

fusion::TsdfConfig TsdfFor(const CaptureConfig& c) {
  fusion::TsdfConfig t;
  t.voxel_m = c.voxel_m;
  t.truncation_m = c.truncation_voxels * c.voxel_m;
  t.max_depth_m = c.max_depth_m;
  t.weighting = c.weighting;
  return t;
}

}  // namespace

CapturePipeline::CapturePipeline(const Rig& rig, const CaptureConfig& config)
    : rig_(rig), config_(config), volume_(TsdfFor(config)) {
  sensors_.resize(rig.size());
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const CameraModel& cam = rig.sensors[i].depth_camera;
    Sensor& s = sensors_[i];
    s.ideal = cam.intrinsics;  // same size and focal length, distortion removed
    if (!cam.distortion.IsZero()) s.map = BuildUndistortMap(cam, s.ideal);
  }
}

CaptureResult CapturePipeline::Process(const FrameSet& set, const Parallel& pool,
                                       const Transform3d& T_world_rig) {
  CaptureResult out;
  volume_.Clear();
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= sensors_.size() || f.depth.raw.empty()) continue;
    const SensorCalibration& cal = rig_.sensors[f.sensor_id];
    Sensor& s = sensors_[f.sensor_id];
    const bool masked = config_.use_masks && !f.mask.empty();

    auto t0 = Clock::now();
    const MaskImage* mask = masked ? &f.mask : nullptr;
    if (!s.map.src_x.empty()) {
      // Nearest-neighbour resampling keeps depth edges sharp (no blend of foreground and
      // background).
      RemapNearest(f.depth.raw.view(), s.map, s.undistorted.raw);
      if (masked) {
        RemapNearest(f.mask.view(), s.map, s.mask);
        mask = &s.mask;
      }
    } else {
      s.undistorted.raw = f.depth.raw;  // into a reused buffer: the filter below edits it
    }
    s.undistorted.units_per_m = f.depth.units_per_m;
    if (config_.remove_flying_pixels) {
      out.flying_pixels_removed +=
          preprocess::RemoveFlyingPixels(s.undistorted, config_.flying, s.scratch);
    }
    const DepthImage* depth = &s.undistorted;
    auto t1 = Clock::now();
    (void)volume_.Integrate({depth, nullptr, s.ideal, T_world_rig * cal.T_rig_depth, mask}, pool);
    auto t2 = Clock::now();
    out.times.undistort_ms += Ms(t0, t1);
    out.times.fuse_ms += Ms(t1, t2);
    ++out.cameras_used;
  }
  const auto t0 = Clock::now();
  meshing::MarchingCubesConfig mc;
  mc.colors = false;
  out.mesh = meshing::ExtractMesh(volume_, pool, {}, mc);
  out.times.mesh_ms = Ms(t0, Clock::now());
  out.blocks = volume_.num_blocks();
  return out;
}

}  // namespace telemesh::pipeline
