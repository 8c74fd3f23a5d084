// Volumes built from point clouds instead of depth images, for the `occupancy` (seed 002) and
// `hoppe` (seed 000, Hoppe et al. 1992) surface methods. Both stage the field in a dense grid over
// the points' box (fast: no hashing per point), then copy the touched 8^3 blocks into a TsdfVolume,
// so the same marching cubes meshes every method.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"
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
  // Occupancy with one blur pass: the blurred field only in the blocks it reaches. block_slot maps
  // each block of the points' box to its slot (-1: none); slot s holds 8^3 voxels at
  // slots[512 s], zero again after each call, and slot_block its block of the box.
  std::vector<std::int32_t> block_slot;
  std::vector<float> slots;
  std::vector<std::uint8_t> occupied;
  std::vector<std::int32_t> slot_block;
  std::vector<std::uint32_t> voxel_code;  // per point: (block of the box << 9) | voxel in it
};

// The largest staging grid accepted (voxels); a box larger than this is refused with an error that
// gives its size, so a stray far point cannot allocate gigabytes.
inline constexpr std::int64_t kMaxDenseVoxels = std::int64_t{1} << 27;

// Clears `volume` and fills it with the occupancy field of `points` (world coordinates, voxel size
// from the volume's config): tsdf = iso - blurred occupancy (negative inside), weight 1 in every
// block where the field is non-zero; the blur runs on `pool`. With one pass (the default) each
// occupied voxel adds the [1 2 1]^3 / 64 kernel to its 27 neighbours in block-sparse staging, the
// same values the dense separable blur gives (sums of powers of two: exact in float), without a
// dense grid of the points' box. Returns the blocks written, sorted.
Expected<std::vector<BlockIndex>> BuildOccupancyVolume(std::span<const Eigen::Vector3f> points,
                                                       const OccupancyConfig& config,
                                                       TsdfVolume& volume,
                                                       PointVolumeScratch& scratch,
                                                       const Parallel& pool);

// Clears `volume` and fills it with the signed distance to the tangent plane of the nearest point
// (points with unit normals pointing out of the surface), divided by the volume's truncation, only
// in the band around the points; voxels outside it stay unobserved, so marching cubes makes no
// surface away from the data. Returns the blocks written.
Expected<std::vector<BlockIndex>> BuildHoppeVolume(std::span<const Eigen::Vector3f> points,
                                                   std::span<const Eigen::Vector3f> normals,
                                                   const HoppeConfig& config, TsdfVolume& volume,
                                                   PointVolumeScratch& scratch);

}  // namespace telemesh::fusion
