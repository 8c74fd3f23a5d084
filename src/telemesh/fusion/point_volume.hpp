// Volumes built from point clouds instead of depth images, for the `occupancy` (seed 002) and
// `hoppe` (seed 000, Hoppe et al. 1992) surface methods. Both stage the field in a dense grid over
// the points' box (fast: no hashing per point), then copy the touched 8^3 blocks into a TsdfVolume,
// so the same marching cubes meshes every method.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/fusion/frame_tsdf.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion {

struct OccupancyConfig {
  // Binomial [1 2 1]/4 blur passes per axis over the 0/1 occupancy: 0 gives seed 002's raw
  // occupancy (a voxel staircase); 1-2 give a smooth surface.
  int smoothing_passes = 1;
  // The surface is where the blurred occupancy crosses this level. On the studio at 1 cm, 0.3
  // puts both sheets of the shell 1 cm off (F@1cm 0.54), 0.4 gives 0.84, 0.5 opens holes.
  float iso = 0.4f;
};

struct HoppeConfig {
  int band_voxels = 2;          // each point writes the voxels within this many voxels of it
  float max_tangential = 1.5f;  // in voxels: farther from the point along its tangent plane is
                                // beyond the sampled surface (Hoppe's rho + delta test)
};

// Staging buffers, reused between frames.
struct PointVolumeScratch {
  std::vector<float> field;
  std::vector<float> weight_or_dist;  // occupancy: blur temp; hoppe: squared distance to nearest
  // Occupancy with one blur pass: a byte per voxel of the points' box, block by block, and a flag
  // per block (both all zero between calls); the candidate blocks, their blurred sums and the
  // blocks written.
  std::vector<std::uint8_t> occupied;
  std::vector<std::uint8_t> block_flag;
  std::vector<std::int32_t> candidates;
  std::vector<std::uint8_t> sums;
  std::vector<std::uint8_t> nonzero;
  std::vector<void*> blocks;  // the blocks written (TsdfBlock or FrameTsdfBlock)
  std::vector<std::int32_t> block_source;
  // After BuildOccupancyVolume: the points it used (those inside the crop box, if one was given).
  std::size_t points_used = 0;
  // Occupancy from depth views: ray slopes per column and row; the points, when they are needed
  // all at once.
  std::vector<float> ray_x, ray_y;
  std::vector<float> column_x, column_y, column_z;  // per column: its ray's part of the voxel step
  std::vector<Eigen::Vector3f> row_dir;             // per row: the rest
  std::vector<Eigen::Vector3f> points;
};

// An axis-aligned box; points outside it are left out.
struct CropBox {
  Eigen::Vector3f lo, hi;
};

// The largest staging grid accepted (voxels); a box larger than this is refused with an error that
// gives its size, so a stray far point cannot allocate gigabytes.
inline constexpr std::int64_t kMaxDenseVoxels = std::int64_t{1} << 27;

// Clears `volume` and fills it with the occupancy field of `points` (world coordinates, voxel size
// from the volume's config): tsdf = iso - blurred occupancy (negative inside), weight 1 in every
// block where the field is non-zero; it runs on `pool`. With one pass (the default) the blur is
// done in bytes, block by block, over the blocks next to occupied ones: the same values the dense
// float blur gives (sums of powers of two: exact), without a float grid of the points' box. With
// `crop`, only the points inside it count (and it bounds the staging grid: no pass over the points
// to find their box). Returns the blocks written, sorted.
Expected<std::vector<BlockIndex>> BuildOccupancyVolume(
    std::span<const Eigen::Vector3f> points, const OccupancyConfig& config, TsdfVolume& volume,
    PointVolumeScratch& scratch, const Parallel& pool, const CropBox* crop = nullptr);

// One camera's depth as the points of an occupancy volume: every pixel of the box [x0, x1) x
// [y0, y1) (the whole image when empty) with depth != 0 and, with a mask, mask != 0, back-projected
// through the pinhole and placed in the world by T_world_cam.
struct OccupancyView {
  const DepthImage* depth = nullptr;
  const MaskImage* mask = nullptr;  // may be null
  PinholeIntrinsics intrinsics;
  Transform3d T_world_cam;
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

// The occupancy volume of the views' points, without a point array: with one blur pass and a crop
// box each pixel is quantized as it is back-projected (four at a time, in parallel over rows),
// with the pinhole, the pose and the voxel size folded into one multiply-add per axis: the volume
// of the points overload but for voxels a rounding away from a point (tested). Without a crop
// box, or with more passes, it collects the points first and calls the points overload.
// kInvalidArgument for a view without depth or with a mask of another size.
Expected<std::vector<BlockIndex>> BuildOccupancyVolume(
    std::span<const OccupancyView> views, const OccupancyConfig& config, TsdfVolume& volume,
    PointVolumeScratch& scratch, const Parallel& pool, const CropBox* crop = nullptr);

// The same occupancy (one blur pass, inside `crop`) in a FrameTsdf, the layout marching cubes
// reads fastest: a voxel's tsdf is iso - blurred occupancy, every voxel of a written block
// observed. kInvalidArgument for more passes (and as above).
Expected<std::vector<BlockIndex>> BuildOccupancyVolume(std::span<const OccupancyView> views,
                                                       const OccupancyConfig& config,
                                                       FrameTsdf& volume,
                                                       PointVolumeScratch& scratch,
                                                       const Parallel& pool, const CropBox& crop);

// Clears `volume` and fills it with the signed distance to the tangent plane of the nearest point
// (points with unit normals pointing out of the surface), divided by the volume's truncation, only
// in the band around the points; voxels outside it stay unobserved, so marching cubes makes no
// surface away from the data. Returns the blocks written.
Expected<std::vector<BlockIndex>> BuildHoppeVolume(std::span<const Eigen::Vector3f> points,
                                                   std::span<const Eigen::Vector3f> normals,
                                                   const HoppeConfig& config, TsdfVolume& volume,
                                                   PointVolumeScratch& scratch);

}  // namespace telemesh::fusion
