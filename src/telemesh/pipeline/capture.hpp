// The telepresence capture job, frame by frame: undistort each camera's depth, drop flying pixels,
// fuse every camera of a frame set into a fresh TSDF (only foreground pixels when the frames carry
// masks), and mesh it. Later stages (texture, codec, transport) attach to the mesh this returns.
// Per-stage times are part of the result.
#pragma once

#include <cstdint>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"
#include "telemesh/preprocess/depth_filter.hpp"

namespace telemesh::pipeline {

struct CaptureConfig {
  float voxel_m = 0.01f;
  float truncation_voxels = 4.0f;
  bool use_masks = true;  // fuse only pixels the frame's mask marks as foreground, when it has one
  float max_depth_m = 4.5f;
  fusion::TsdfWeighting weighting = fusion::TsdfWeighting::kDepthNoise;
  bool remove_flying_pixels = true;
  preprocess::FlyingPixelConfig flying;
};

struct StageTimes {
  double undistort_ms = 0;
  double fuse_ms = 0;
  double mesh_ms = 0;
  double total_ms() const { return undistort_ms + fuse_ms + mesh_ms; }
};

struct CaptureResult {
  TriangleMesh mesh;  // world (rig) coordinates
  StageTimes times;
  std::size_t cameras_used = 0;
  std::size_t blocks = 0;
  std::int64_t flying_pixels_removed = 0;
};

// Holds per-sensor undistortion maps and buffers, so each frame allocates little. Thread-safety:
// one Process at a time; it runs in parallel on the pool it is given.
class CapturePipeline {
 public:
  CapturePipeline(const Rig& rig, const CaptureConfig& config);

  // Reconstructs one frame set. Frames of sensors missing from the set are simply not fused;
  // T_world_rig is the rig's pose (identity for a fixed rig).
  CaptureResult Process(const FrameSet& set, const Parallel& pool,
                        const Transform3d& T_world_rig = Transform3d::Identity());

 private:
  struct Sensor {
    PinholeIntrinsics ideal;  // the undistorted depth camera the TSDF sees
    UndistortMap map;         // empty when the depth camera has no distortion
    DepthImage undistorted;
    MaskImage mask;
    Image<std::uint16_t> scratch;
  };
  Rig rig_;
  CaptureConfig config_;
  std::vector<Sensor> sensors_;
  fusion::TsdfVolume volume_;
};

}  // namespace telemesh::pipeline
