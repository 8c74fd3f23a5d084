// Scanning a scene with one moving RGB-D camera: each frame is tracked against a raycast of the map
// at the last pose (frame to model, KinectFusion), fused into the growing TSDF map, and the blocks
// it changed are re-meshed into the per-block mesh store (the deltas a viewer receives). Tracking
// that fails its checks is retried against recent keyframes; a frame that stays lost is not fused.
#pragma once

#include <filesystem>
#include <optional>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/fusion/block_swap.hpp"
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
  // The map is raycast for tracking at 1/model_stride of the camera's resolution per axis (1 or
  // 2): at 2, a quarter of the rays, while a 2 cm voxel at 2 m still spans over two model pixels.
  int model_stride = 2;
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

  // Bounded memory: from now on, blocks farther than radius_m from the camera move into a zstd
  // pack file at `path` (scratch space, created or truncated) and come back when the camera
  // returns. Their meshes stay in the store. kInvalidArgument when radius_m does not cover the
  // depth range with a margin (max depth + truncation + 0.75 m); kIo when the file cannot be made.
  Status EnableSwap(const std::filesystem::path& path, float radius_m);
  // The blocks in the swap file (0 without one), and the swap itself (nullptr without one).
  std::size_t swapped_blocks() const { return swap_ ? swap_->stored_blocks() : 0; }
  fusion::BlockSwap* swap() { return swap_ ? &*swap_ : nullptr; }
  // Continues a saved scan: `map` (loaded with this config's TsdfConfig, fusion/map_file.hpp)
  // becomes the map, its blocks are
  // meshed at the next mesh update, and the next frame is tracked from T_world_cam (where the
  // saved scan ended) instead of starting a new origin. Only before the first frame;
  // kInvalidArgument otherwise or for another voxel size.
  Status Resume(fusion::TsdfVolume map, const Transform3d& T_world_cam);

  const fusion::TsdfVolume& map() const { return map_; }
  const meshing::BlockMeshStore& meshes() const { return meshes_; }
  // The pose of every processed frame (lost frames keep their guess), in order.
  const std::vector<Transform3d>& trajectory() const { return trajectory_; }
  std::size_t lost_frames() const { return lost_; }

 private:
  ScanConfig config_;
  PinholeIntrinsics K_;
  PinholeIntrinsics K_model_;  // K_ at 1/model_stride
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
  // Swapping (EnableSwap): the radius, and where the camera was at the last swap in / out.
  std::optional<fusion::BlockSwap> swap_;
  float swap_radius_m_ = 0;
  Eigen::Vector3d swapped_in_at_, swapped_out_at_;
  std::optional<Transform3d> resume_pose_;
  Status UpdateSwap(const Transform3d& T_world_cam);
};

}  // namespace telemesh::pipeline
