// The telepresence capture job, frame by frame: for each camera of a frame set, undistort
// the depth, clean it (range gate, temporal median, hole filling, bilateral, flying pixels), find
// the people (dataset masks, z_max, a learned background, the floor plane, connected components),
// then build a surface from every camera with the chosen method — tsdf (default), occupancy
// (seed 002), hoppe (seed 000) or organized (seed 001) — and clean the mesh (small components,
// Taubin smoothing, decimation). Per-stage times and warnings are part of the result. Texture,
// codec and transport attach to the mesh this returns.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/frame_tsdf.hpp"
#include "telemesh/fusion/point_volume.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/cleanup.hpp"
#include "telemesh/meshing/marching_cubes.hpp"
#include "telemesh/meshing/organized.hpp"
#include "telemesh/meshing/stitch.hpp"
#include "telemesh/preprocess/depth_filter.hpp"
#include "telemesh/preprocess/normals.hpp"
#include "telemesh/preprocess/segmentation.hpp"
#include "telemesh/texture/texture.hpp"

namespace telemesh::pipeline {

namespace internal {
struct CaptureAccess;
}  // namespace internal

enum class SurfaceMethod : std::uint8_t { kTsdf, kOccupancy, kHoppe, kOrganized };
// "tsdf", "occupancy", "hoppe", "organized"; kInvalidArgument naming the choices otherwise.
Expected<SurfaceMethod> ParseSurfaceMethod(std::string_view name);
std::string_view SurfaceMethodName(SurfaceMethod m);

// Where the hoppe method's point normals come from. kGrid: the depth image's neighbours, turned
// towards the camera (fast, and the default). kKnnTree: Hoppe et al. as seed 000 has it — planes
// fitted to the k nearest neighbours, oriented by a minimum spanning tree. kKnnSensor: the same
// planes, each turned towards the camera that measured the point.
enum class HoppeNormals : std::uint8_t { kGrid, kKnnTree, kKnnSensor };
// "grid", "knn-tree", "knn-sensor"; kInvalidArgument ("hoppe-normals: ...") naming the choices.
Expected<HoppeNormals> ParseHoppeNormals(std::string_view name);
std::string_view HoppeNormalsName(HoppeNormals n);

struct DepthCleanupConfig {
  float min_depth_m = 0.3f;  // range gate; the sensor's own range applies too
  float max_depth_m = 4.5f;
  bool temporal_median = false;
  bool fill_holes = false;
  preprocess::HoleFillConfig holes;
  bool bilateral = false;
  preprocess::BilateralConfig bilateral_config;
  bool remove_flying_pixels = true;
  preprocess::FlyingPixelConfig flying;
  // Clean only the box of the foreground when only the frame's mask or z_max selects it and the
  // method reads nothing else (occupancy, hoppe, organized); depth outside the box is then 0. The
  // mesh is the same either way (tests/pipeline/capture_test.cpp); false cleans the whole image.
  bool foreground_box = true;
};

struct SegmentationConfig {
  bool use_masks =
      true;  // a frame's own mask (datasets, the simulator's body index) when it has one
  float z_max_m = 0.0f;    // seed 002: keep only what is nearer; 0 = off
  bool background = true;  // apply the learned background model once LearnBackground has run
  preprocess::BackgroundModel::Config background_config;
  bool remove_floor = false;
  Eigen::Vector3d up_world = Eigen::Vector3d::UnitZ();  // for the floor's orientation
  preprocess::FloorConfig floor;
  bool components = false;  // keep only people-sized depth-connected components (body index)
  preprocess::ComponentConfig component_config;
};

struct CleanupConfig {
  std::size_t min_component_triangles = 50;  // 0 = keep every component
  int taubin_iterations = 0;                 // 0 = no smoothing
  std::size_t target_triangles = 0;          // 0 = no decimation
  bool sloppy_decimation = false;            // vertex clustering: faster, coarser (DecimateConfig)
};

struct CaptureConfig {
  SurfaceMethod method = SurfaceMethod::kTsdf;
  float voxel_m = 0.01f;
  float truncation_voxels = 4.0f;
  fusion::TsdfWeighting weighting = fusion::TsdfWeighting::kDepthNoise;
  bool carve_background =
      true;  // tsdf: masked-out pixels carve free space (fusion/tsdf_volume.hpp)
  fusion::OccupancyConfig occupancy;
  // occupancy: when the cameras' point spacing (depth / focal length at the points) is above 0.8 of
  // the voxel, the occupancy shell breaks into fragments; blur it with `sparse_occupancy` instead.
  // Studio at 5 mm (Kinect v2 at 2 m, 5.5 mm spacing): visible F@1cm 0.13 with the default, 0.84
  // with 3 passes at level 0.15 (both sheets then sit ~5 mm off the surface).
  bool adapt_occupancy = true;
  fusion::OccupancyConfig sparse_occupancy{.smoothing_passes = 3, .iso = 0.15f};
  fusion::HoppeConfig hoppe;
  HoppeNormals hoppe_normals = HoppeNormals::kGrid;
  preprocess::TangentPlaneConfig tangent_planes;  // k for the knn normals
  meshing::OrganizedConfig organized;
  // organized: zip the cameras' meshes together across the gap between them (seed 001's
  // front/back gap; meshing/stitch.hpp).
  bool stitch = true;
  meshing::StitchConfig stitch_config;
  // occupancy / hoppe: drop points outside the robust box of the frame's points (the 1st to 99th
  // percentile per axis, grown by this margin). Mask pixels on a silhouette often carry the
  // background's depth; one of them metres away would make the dense staging grid huge.
  float point_box_margin_m = 0.15f;  // < 0 = keep every point
  DepthCleanupConfig depth;
  SegmentationConfig segmentation;
  CleanupConfig cleanup;
  // Colour from the frames' colour images, when they have them (false: no colour views at all).
  bool vertex_colors = true;
  texture::VertexColorConfig vertex_color;  // visibility and weights, for every texture mode
  texture::TextureConfig texture;           // vertex (default), views, atlas or none
  // A camera whose capture time is farther than this from the frame set's is used, with a warning.
  double sync_tolerance_ms = 20.0;
};

// Per-stage wall times of one Process (summed over the cameras). The first six partition the frame
// (total_ms); the named ones after them say the same time by what the method did.
struct StageTimes {
  double undistort_ms = 0;  // undistortion and depth clean-up (= depth_cleanup_ms)
  double segment_ms = 0;    // masks, background, floor, components
  double fuse_ms = 0;       // the method's volume (or grid triangulation) from every camera
  double mesh_ms = 0;       // marching cubes (organized: stitching the cameras' meshes)
  double cleanup_ms = 0;    // components, smoothing, decimation, normals
  double texture_ms = 0;    // texture (per-vertex colour, best-view UVs or the atlas)
  // Undistortion, range gate, temporal median, hole filling, bilateral, flying pixels.
  double depth_cleanup_ms = 0;
  double triangulate_ms = 0;  // organized: every camera's depth-grid mesh (its fuse_ms); else 0
  double stitch_ms = 0;       // organized: zipping the cameras' meshes (its mesh_ms); else 0
  double total_ms() const {
    return undistort_ms + segment_ms + fuse_ms + mesh_ms + cleanup_ms + texture_ms;
  }
};

struct CaptureResult {
  TriangleMesh mesh;  // world (rig) coordinates, with vertex normals
  // views: the cameras' tiled colour images; atlas: the baked atlas; empty otherwise.
  ColorImage texture;
  texture::TextureResult texturing;
  StageTimes times;
  std::size_t cameras_used = 0;
  std::size_t blocks = 0;
  std::size_t points = 0;  // points fed to occupancy / hoppe
  // Flying pixels removed, within the box each camera's clean-up covered (DepthCleanupConfig).
  std::int64_t flying_pixels_removed = 0;
  int people = -1;  // people found by the components step (-1 = step off)
  meshing::ComponentStats components;
  // Problems that did not stop the frame ("camera back: no frame in this set"); empty when none.
  std::vector<std::string> warnings;

  // Back to a fresh result, keeping the buffers' memory (mesh, texture, warnings). The texture
  // keeps its pixels until the texture step rewrites or empties it: the views mode then clears only
  // what last frame's crops wrote.
  void Clear() {
    mesh.Clear();
    texturing = {};
    times = {};
    cameras_used = blocks = points = 0;
    flying_pixels_removed = 0;
    people = -1;
    components = {};
    warnings.clear();
  }
};

// Holds per-sensor undistortion maps, filters' state and buffers, so each frame allocates little.
// Thread-safety: one Process at a time; it runs in parallel on the pool it is given.
class CapturePipeline {
 public:
  // The benchmark harness reads each camera's last input (pipeline/internal/capture_access.hpp).
  friend struct internal::CaptureAccess;

  CapturePipeline(const Rig& rig, const CaptureConfig& config);

  const CaptureConfig& config() const { return config_; }
  // The tiled texture's layout (views mode): the rig's colour cameras, as receivers lay it out.
  const texture::TileLayout& tile_layout() const { return tile_layout_; }

  // Adds a frame set of the empty scene (or of the scene before anyone enters) to each camera's
  // background model; Process removes that background afterwards.
  Status LearnBackground(const FrameSet& set);

  // Reconstructs one frame set. Cameras missing from the set, out of sync or with an empty mask
  // are reported in `warnings`; the others still make the mesh. T_world_rig is the rig's pose
  // (identity for a fixed rig).
  CaptureResult Process(const FrameSet& set, const Parallel& pool,
                        const Transform3d& T_world_rig = Transform3d::Identity());
  // The same into `out`, whose buffers (mesh, texture, warnings) are reused: a live loop that
  // keeps one result allocates nothing per frame once they have grown.
  void Process(const FrameSet& set, const Parallel& pool, CaptureResult& out,
               const Transform3d& T_world_rig = Transform3d::Identity());

  // A static scene seen over many frame sets (reconstruct --static): Accumulate fuses each set at
  // its rig pose into the same volume (or point set), adding its times and warnings to `stats`;
  // MeshAccumulated meshes everything so far and starts over.
  void Accumulate(const FrameSet& set, const Parallel& pool, const Transform3d& T_world_rig,
                  CaptureResult& stats);
  CaptureResult MeshAccumulated(const Parallel& pool);

 private:
  struct Sensor {
    PinholeIntrinsics ideal;  // the undistorted depth camera every method sees
    UndistortMap map;         // empty when the depth camera has no distortion
    DepthImage undistorted;
    MaskImage mask;
    const MaskImage* used_mask = nullptr;  // the last Segment's mask when it was not `mask`
    Image<std::uint16_t> scratch;
    preprocess::TemporalMedian median;
    preprocess::BackgroundModel background;
    BodyIndexImage body;
    // The pixels CleanDepth cleaned (the foreground's box or the whole image); depth is 0 outside.
    preprocess::PixelBox roi;
  };
  // The box of the pixels the segmentation can keep when only the frame's mask or z_max selects
  // them and the method reads nothing else; the whole image otherwise. `gate`: CleanDepth's range.
  preprocess::PixelBox ForegroundBox(const RGBDFrame& f, const Sensor& s, const DepthImage& depth,
                                     preprocess::RawRange gate) const;
  // Whether a segmentation step reads the whole image and rewrites the mask: the background
  // model, the floor fit or the components.
  bool WholeImageSegmentation(const Sensor& s) const;
  // Undistorts and cleans frame f's depth into its sensor's buffer; with foreground_only, only
  // inside ForegroundBox (zero outside).
  void CleanDepth(const RGBDFrame& f, Sensor& s, const Parallel& pool, CaptureResult& out,
                  bool foreground_only);
  // The mask to use (nullptr = every pixel); empty = true when it keeps no valid depth.
  const MaskImage* Segment(const RGBDFrame& f, std::size_t sensor, const Transform3d& T_world_cam,
                           CaptureResult& out, bool& empty);
  // Appends the camera's valid pixels as world points (with normals or view rays for hoppe);
  // stride n > 1 takes every n-th row and column only (not with grid normals).
  void AppendPoints(const Sensor& s, const MaskImage* mask, const Transform3d& T_world_cam,
                    const Parallel& pool, int stride = 1);
  // occupancy in Process: every 8th row and column of each camera is enough for the crop box's
  // percentiles and the point spacing (1,600 points of the desk frame's 105K); the volume reads
  // the depth itself (occupancy_views_).
  static constexpr int kOccupancySampleStride = 8;
  // The 1st to 99th percentile box of the points per axis, grown by point_box_margin_m; false
  // when cropping is off or there are too few points.
  bool RobustPointBox(fusion::CropBox& box);
  void CropPoints(const fusion::CropBox& box);
  void FuseCameras(const FrameSet& set, const Parallel& pool, const Transform3d& T_world_rig,
                   CaptureResult& out);
  void FinishMesh(const Parallel& pool, CaptureResult& out, bool texture);
  void Restart();

  Rig rig_;
  CaptureConfig config_;
  std::vector<Sensor> sensors_;
  fusion::TsdfVolume volume_;
  // tsdf in Process: the frame set's cameras fused at once into a per-frame volume.
  fusion::FrameTsdf frame_volume_;
  std::vector<fusion::DepthFrameInput> frame_inputs_;
  std::vector<fusion::OccupancyView> occupancy_views_;
  bool per_frame_ = false;  // in Process (not Accumulate)
  fusion::PointVolumeScratch point_scratch_;
  meshing::OrganizedScratch organized_scratch_;
  meshing::StitchScratch stitch_scratch_;
  meshing::ExtractScratch extract_scratch_;
  meshing::MeshScratch mesh_scratch_;
  preprocess::ComponentScratch component_scratch_;
  std::vector<Eigen::Vector3f> points_, normals_;  // normals_: kKnnSensor keeps view rays there
  preprocess::TangentPlaneScratch tangent_scratch_;
  std::vector<Eigen::Vector3f> plane_centres_, plane_normals_;
  std::vector<float> axis_scratch_;
  std::vector<std::uint32_t> row_count_;         // AppendPoints: points per row, then offsets
  std::vector<float> ray_x_, ray_y_;             // AppendPoints: (x - cx) / fx, (y - cy) / fy
  float point_spacing_m_ = 0;                    // the largest of the cameras' median point spacing
  std::vector<texture::ColorView> color_views_;  // of the frame set being processed
  texture::TileLayout tile_layout_;              // of the rig's colour cameras
  texture::TextureScratch texture_scratch_;
  std::vector<std::uint8_t> seen_;
};

}  // namespace telemesh::pipeline
