// A sparse truncated signed distance volume of 8^3-voxel blocks (voxel hashing, Niessner et al.
// 2013) that grows as a camera moves (a room scan), integrated projectively from depth images
// (Curless & Levoy 1996; KinectFusion, Newcombe et al. 2011). Blocks are structs of arrays (tsdf
// and weight as floats, colour in its own channel only once a colour image is integrated), found
// through an open-addressing table; the voxel loop, the band march that finds the blocks a frame
// touches and marching cubes are FrameTsdf's (fusion/internal/tsdf_kernel.hpp). Integration
// reports the blocks it changed, the contract from fusion to meshing.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::fusion {

inline constexpr int kBlockSide = 8;  // voxels per block side
inline constexpr int kBlockVoxels = kBlockSide * kBlockSide * kBlockSide;

// Integer coordinates of a block; block b covers voxels [8 b, 8 b + 8) on each axis.
struct BlockIndex {
  std::int32_t x = 0, y = 0, z = 0;
  friend bool operator==(const BlockIndex&, const BlockIndex&) = default;
  friend auto operator<=>(const BlockIndex&, const BlockIndex&) = default;
};

// 64-bit key of a block index (21 bits per axis, offset binary): unique for |coordinate| < 2^20.
std::uint64_t BlockKey(BlockIndex b);

enum class TsdfWeighting {
  kConstant,    // every observation weighs 1 (Open3D, KinectFusion)
  kDepthNoise,  // 1 / sigma_z(z)^2 with the Kinect axial noise model of Nguyen et al. 2012,
                // normalised to 1 at 1 m
};

struct TsdfConfig {
  float voxel_m = 0.01f;
  float truncation_m = 0.04f;  // the band |sdf| <= truncation around each surface
  // > 0: depth-adaptive truncation, max(truncation_m, truncation_sigmas * sigma_z(z)) with the
  // Kinect axial noise sigma_z of the pixel's depth z (Nguyen et al. 2012), so the band covers the
  // noise of far surfaces (3 sigmas: 4 cm at 3.3 m, 8 cm at 4 m). TsdfVolume only; FrameTsdf
  // ignores it.
  float truncation_sigmas = 0.0f;
  float max_weight = 128.0f;  // running average saturates here, so the volume still adapts
  float min_depth_m = 0.1f;
  float max_depth_m = 5.0f;
  TsdfWeighting weighting = TsdfWeighting::kConstant;
  // Back-project every n-th pixel per axis to find the blocks a frame touches. 2 costs a quarter as
  // much but misses the slivers of blocks at surface edges (on 7-Scenes at 1 cm: 5 % fewer blocks,
  // F@1cm 0.951 vs 0.954).
  int allocation_stride = 1;
};

// One block, structure of arrays: voxel (x, y, z) at (z * 8 + y) * 8 + x (x fastest).
struct TsdfBlock {
  BlockIndex index;
  std::array<float, kBlockVoxels> tsdf;    // signed distance / truncation, in [-1, 1]; positive
                                           // in front of the surface
  std::array<float, kBlockVoxels> weight;  // 0 = never observed
};
// A block's colour channel (TsdfVolume::color), voxels as in TsdfBlock.
using TsdfColorBlock = std::array<Rgb8, kBlockVoxels>;

// One depth frame to integrate: undistorted depth (remap distorted sensors first, core/camera.hpp),
// its pinhole intrinsics, the camera's pose, and optionally a colour image registered to the depth
// image (same size).
struct DepthFrameInput {
  const DepthImage* depth = nullptr;
  const ColorImage* color = nullptr;  // may be null
  PinholeIntrinsics intrinsics;
  Transform3d T_world_cam;
  const MaskImage* mask = nullptr;  // may be null; 0 = not this surface (see carve_masked)
  // With a mask: a pixel the mask rejects still says the space in front of its depth is empty, so
  // voxels farther than the truncation in front of it are updated as free space (+1). This closes
  // the surface along the person's silhouette instead of leaving a truncation-wide fringe open.
  // Without it, rejected pixels are ignored.
  bool carve_masked = false;
};

class TsdfVolume {
 public:
  explicit TsdfVolume(const TsdfConfig& config = {});

  const TsdfConfig& config() const { return config_; }
  // Fuses one frame; returns the (sorted, unique) indices of the blocks it allocated or updated.
  // A colour image (the depth image's size) turns the colour channel on for every block.
  // Thread-safety: one Integrate at a time; it runs in parallel on `pool`.
  std::vector<BlockIndex> Integrate(const DepthFrameInput& frame, const Parallel& pool);
  // Takes back what Integrate(frame) added to the tsdf and weights (the same frame, pose and
  // config): exact while no voxel's weight saturated at max_weight in between. Colour is kept.
  // Allocates nothing; returns the existing blocks it changed (sorted, unique).
  std::vector<BlockIndex> Deintegrate(const DepthFrameInput& frame, const Parallel& pool);

  std::size_t num_blocks() const { return num_blocks_; }
  // Block i in allocation order, i < num_blocks(). References stay valid until Clear(), after which
  // they may point at other blocks.
  const TsdfBlock& block(std::size_t i) const { return slabs_[i / kSlabBlocks][i % kSlabBlocks]; }
  // Block i's colours, or nullptr while the colour channel is off (no colour integrated yet).
  const TsdfColorBlock* color(std::size_t i) const {
    return color_ ? &color_slabs_[i / kSlabBlocks][i % kSlabBlocks] : nullptr;
  }
  bool has_color() const { return color_; }
  // The position of the block at `index` (block(Find(index)).index == index), or -1.
  std::int64_t FindId(BlockIndex index) const;
  // The block at `index`, or nullptr if it was never allocated.
  const TsdfBlock* Find(BlockIndex index) const {
    const std::int64_t id = FindId(index);
    return id < 0 ? nullptr : &block(static_cast<std::size_t>(id));
  }
  // The block at `index`, allocated with unobserved voxels if needed (for loading volumes and for
  // tests). References to blocks stay valid until Clear().
  TsdfBlock& Allocate(BlockIndex index) { return Block(FindOrAllocate(BlockKey(index))); }
  // As Allocate, but a new block's voxels are left as they are (a block reused after Clear() keeps
  // old values): for callers that write every voxel.
  TsdfBlock& AllocateForOverwrite(BlockIndex index) {
    return Block(FindOrAllocate(BlockKey(index), /*reset=*/false));
  }
  // The colour channel of the block at `index` (allocated as Allocate does), turning the channel
  // on for every block if it is off.
  TsdfColorBlock& AllocateColor(BlockIndex index);
  // Removes the block at `index` (false if there is none). The last block moves into its place:
  // block ids past it, and references to the last block, change.
  bool Remove(BlockIndex index);
  // World position of the centre of global voxel (i, j, k) (block * 8 + local).
  Eigen::Vector3f VoxelCenter(int i, int j, int k) const {
    return {static_cast<float>(i) * config_.voxel_m, static_cast<float>(j) * config_.voxel_m,
            static_cast<float>(k) * config_.voxel_m};
  }
  // Removes every block, keeping their memory for the next frames (per-frame volumes never
  // page-fault twice).
  void Clear();
  // Bytes held by blocks, colours and the index.
  std::size_t MemoryBytes() const;

 private:
  // Blocks live in fixed slabs, so growing the volume never copies or moves a block (a block copied
  // on every vector reallocation, and the page faults of the copy, were a tenth of integration
  // time).
  static constexpr std::size_t kSlabBlocks = 256;
  std::uint32_t FindOrAllocate(std::uint64_t key, bool reset = true);
  std::vector<BlockIndex> Fuse(const DepthFrameInput& frame, const Parallel& pool, bool remove);
  void EnableColor();
  void Rehash(int bits);
  void EraseSlot(std::size_t slot);
  TsdfBlock& Block(std::size_t i) { return slabs_[i / kSlabBlocks][i % kSlabBlocks]; }
  TsdfColorBlock& Color(std::size_t i) { return color_slabs_[i / kSlabBlocks][i % kSlabBlocks]; }

  TsdfConfig config_;
  std::vector<std::unique_ptr<TsdfBlock[]>> slabs_;
  std::vector<std::unique_ptr<TsdfColorBlock[]>> color_slabs_;  // one per slab once color_
  bool color_ = false;
  std::size_t num_blocks_ = 0;
  std::size_t reset_below_ =
      0;  // blocks [num_blocks_, reset_below_) hold values from before Clear()
  // Open addressing (linear probing) from BlockKey to block position, at most half full.
  std::vector<std::uint64_t> table_keys_;
  std::vector<std::uint32_t> table_slots_;
  int table_bits_ = 0;
  // Per frame, reused: depth in metres (internal::View::depth_m), the band's keys, block ids.
  std::vector<float> depth_m_;
  std::vector<std::vector<std::uint64_t>> chunk_keys_;
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> ids_;
};

}  // namespace telemesh::fusion
