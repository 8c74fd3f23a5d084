// Scanning a scene with one moving RGB-D camera: each frame is tracked against a raycast of the map
// at the last pose (frame to model, KinectFusion), fused into the growing TSDF map, and the blocks
// it changed are re-meshed into the per-block mesh store (the deltas a viewer receives). Tracking
// that fails its checks is retried against recent keyframes; a frame that stays lost is not fused.
#pragma once

#include <optional>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/fusion/raycast.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/block_mesh_store.hpp"
#include "telemesh/tracking/keyframes.hpp"
#include "telemesh/tracking/rgbd_tracker.hpp"

namespace telemesh::pipeline {

struct ScanConfig {
  // 2 cm voxels, a 4-voxel band, depth to 4 m, weighted by the depth noise model.
  fusion::TsdfConfig tsdf{.voxel_m = 0.02f,
                          .truncation_m = 0.08f,
                          .max_depth_m = 4.0f,
                          .weighting = fusion::TsdfWeighting::kDepthNoise};
  tracking::TrackingConfig tracking;
  tracking::KeyframeConfig keyframes;
  // false: every frame is fused at the pose the caller gives (a dataset's reference poses).
  bool track = true;
  bool color = true;  // fuse colour, and track with the photometric term
  // Re-mesh the dirty blocks every n-th frame (their dirt accumulates in between); 0 = never.
  int mesh_every = 1;
};

struct ScanFrameResult {
  Transform3d T_world_cam;
  bool fused = false;
  bool relocalised = false;
  tracking::TrackResult track;  // (not run for the first frame or with track = false)
  std::size_t dirty_blocks = 0;
  meshing::BlockMeshDelta delta;  // the mesh store's changes (empty when not meshed this frame)
  double raycast_ms = 0, track_ms = 0, integrate_ms = 0, mesh_ms = 0;
};

class ScanPipeline {
 public:
  // `K`: the pinhole intrinsics of the (undistorted) depth images, colour registered to them.
  ScanPipeline(const ScanConfig& config, const PinholeIntrinsics& K, const Parallel& pool);

  const ScanConfig& config() const { return config_; }
  // One frame: raw depth (units per metre in the image), colour of the same size or empty, and a
  // pose: required for the first frame (the map's origin) and with track = false, else the guess
  // is the last pose. kInvalidArgument for a frame of another size or a missing pose.
  Expected<ScanFrameResult> Process(const DepthImage& depth, const ColorImage& color,
                                    const std::optional<Transform3d>& T_world_cam = std::nullopt);
  // Re-meshes what is still dirty (call at the end when mesh_every > 1).
  meshing::BlockMeshDelta FlushMesh();

  const fusion::TsdfVolume& map() const { return map_; }
  const meshing::BlockMeshStore& meshes() const { return meshes_; }
  // The pose of every processed frame (lost frames keep their guess), in order.
  const std::vector<Transform3d>& trajectory() const { return trajectory_; }
  std::size_t lost_frames() const { return lost_; }

 private:
  ScanConfig config_;
  PinholeIntrinsics K_;
  const Parallel* pool_;
  fusion::TsdfVolume map_;
  meshing::BlockMeshStore meshes_;
  tracking::RgbdTracker tracker_;
  tracking::KeyframeStore keyframes_;
  std::vector<Transform3d> trajectory_;
  std::size_t lost_ = 0;
  int frames_ = 0;
  // Reused per frame.
  DepthImageM depth_m_;
  fusion::RaycastImages ray_;
  tracking::ModelView model_;
  std::vector<fusion::BlockIndex> dirty_;
};

}  // namespace telemesh::pipeline
