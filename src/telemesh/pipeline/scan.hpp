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
#include "telemesh/tracking/loop_closure.hpp"
#include "telemesh/tracking/pose_graph.hpp"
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
  // The map is raycast at 1 / raycast_downscale of the frame's resolution (1 or 2): the tracker's
  // finest level reads every second frame pixel anyway, and a 2 cm map has no finer detail.
  int raycast_downscale = 2;
  // The guess for a frame is the last pose moved on by the last frame's motion (constant
  // velocity), not the last pose itself.
  bool constant_velocity = true;
  // The photometric term compares with the previous frame's intensity (pixel-aligned with the
  // raycast, which is cast from that frame's pose) instead of the map's voxel colour, which a
  // 2 cm map blurs.
  bool previous_frame_intensity = true;
  // Loop closure: keyframes (loop.keyframe_*) are nodes of a pose graph with odometry edges; a
  // verified revisit adds a loop edge, the graph is optimised, every frame moves with its
  // keyframe, and frames that moved more than reintegrate_* are taken out of the map at their old
  // pose and fused at the new one. For that the scan keeps each fused frame's depth (and colour
  // at half resolution): about 0.85 MB a VGA frame, for the last max_stored_frames frames (older
  // ones stay where they were fused).
  bool loop_closure = true;
  tracking::LoopClosureConfig loop;
  tracking::PoseGraphConfig pose_graph;
  double odometry_sigma_m = 0.01, odometry_sigma_deg = 0.5;  // per keyframe-to-keyframe edge
  double loop_sigma_m = 0.01, loop_sigma_deg = 0.5;
  double reintegrate_translation_m = 0.004, reintegrate_rotation_deg = 0.25;
  std::size_t max_stored_frames = 300;
};

struct ScanFrameResult {
  Transform3d T_world_cam;
  bool fused = false;
  bool relocalised = false;
  bool loop_closed = false;     // a loop closure corrected the map and trajectory this frame
  tracking::TrackResult track;  // (not run for the first frame or with track = false)
  std::size_t dirty_blocks = 0;
  meshing::BlockMeshDelta delta;  // the mesh store's changes (empty when not meshed this frame)
  double raycast_ms = 0, track_ms = 0, integrate_ms = 0, mesh_ms = 0;
  double loop_ms = 0;  // keyframe, detection, and after a closure optimisation and re-integration
  std::size_t reintegrated = 0;  // frames moved in the map by a loop closure this frame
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
  // returns (blocks in memory stay within radius_m + hysteresis_m). Their meshes stay in the
  // store. kInvalidArgument when radius_m does not cover the depth range with a margin (max depth
  // at the image corner + truncation + 0.75 m); kIo when the file cannot be made.
  Status EnableSwap(const std::filesystem::path& path, float radius_m, float hysteresis_m = 1.0f);
  // The smallest radius EnableSwap accepts for this camera and depth range.
  float MinSwapRadius() const;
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
  std::size_t loop_closures() const { return loop_closures_; }
  const tracking::PoseGraph& pose_graph() const { return graph_; }

 private:
  // A frame as the loop closure keeps it: its pose relative to a pose graph node, and what it
  // fused (depth empty once dropped, or when it was not fused).
  struct StoredFrame {
    int node = 0;
    Transform3d T_node_cam;
    DepthImage depth;
    ColorImage color_half;
  };
  void LoopClosure(const tracking::TrackingInput& in, const DepthImage& depth,
                   const ColorImage* color, bool fused, ScanFrameResult& r);
  std::size_t Reintegrate(const std::vector<Transform3d>& old_poses);

  ScanConfig config_;
  PinholeIntrinsics K_;
  const Parallel* pool_;
  fusion::TsdfVolume map_;
  meshing::BlockMeshStore meshes_;
  tracking::RgbdTracker tracker_;
  tracking::KeyframeStore keyframes_;
  std::vector<Transform3d> trajectory_;
  std::size_t lost_ = 0;
  std::size_t loop_closures_ = 0;
  int frames_ = 0;
  // Reused per frame.
  DepthImageM depth_m_;
  fusion::RaycastImages ray_;
  tracking::ModelView model_;
  PinholeIntrinsics K_model_;    // the raycast's grid
  Image<float> prev_intensity_;  // the last tracked frame's grey level on the raycast's grid
  bool have_prev_intensity_ = false;
  bool last_tracked_ = false;  // the last frame was tracked (its motion is a velocity)
  std::vector<fusion::BlockIndex> dirty_;
  // Swapping (EnableSwap): the radius, and where the camera was at the last swap in / out.
  std::optional<fusion::BlockSwap> swap_;
  float swap_radius_m_ = 0, swap_hysteresis_m_ = 1.0f;
  Eigen::Vector3d swapped_in_at_, swapped_out_at_;
  std::optional<Transform3d> resume_pose_;
  Status UpdateSwap(const Transform3d& T_world_cam);
  std::optional<Error> swap_error_;  // from swapping in during re-integration
  // Loop closure.
  tracking::LoopDetector loop_;
  tracking::PoseGraph graph_;
  std::vector<StoredFrame> stored_;
  std::size_t stored_depths_ = 0, oldest_stored_ = 0;
  ColorImage color_full_;  // re-integration's upsampled colour
};

}  // namespace telemesh::pipeline
