// A TSDF rebuilt for every frame set (telepresence): all cameras of one instant fused in one pass
// over the union of the blocks their truncation bands touch. The volume is rebuilt each frame and
// coloured later by the texture stage, so a voxel keeps only its fused tsdf (4 bytes, against 12
// in TsdfVolume): no colour and no running weight across frames. Each camera updates exactly the
// blocks its own band touches, as a sequence of TsdfVolume::Integrate calls would, and the
// weighted average of the cameras' observations is formed in registers, so the surface is the one
// per-camera integration gives (within float rounding). Marching cubes reads this layout directly
// (meshing/marching_cubes.hpp). The voxel loop runs a row of a block (8 voxels) in two SSE2 halves,
// or in one AVX2 register where the CPU has AVX2 (chosen at run time, core/cpu_features.hpp; no
// FMA, so both give bit-identical volumes); set_kernel forces one for tests and benchmarks.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion {

struct FrameTsdfBlock {
  // The tsdf of a voxel no camera observed (every observed value is in [-1, 1]).
  static constexpr float kUnobserved = 2.0f;
  BlockIndex index;
  std::array<float, kBlockVoxels> tsdf;  // x fastest, then y, then z
};

// The voxel loop's instruction set: kAuto picks AVX2 where CpuHasAvx2(), else SSE2; kAvx2 falls
// back to SSE2 on a CPU without it.
enum class FrameTsdfKernel { kAuto, kSse2, kAvx2 };

class FrameTsdf {
 public:
  // Uses voxel_m, truncation_m, min/max_depth_m, weighting and allocation_stride of `config`
  // (max_weight does not apply: no voxel is observed more than once per camera).
  explicit FrameTsdf(const TsdfConfig& config = {});

  const TsdfConfig& config() const { return config_; }
  void set_kernel(FrameTsdfKernel kernel) { kernel_ = kernel; }
  // The kernel the next Fuse runs (kSse2 or kAvx2).
  FrameTsdfKernel kernel() const;
  // Replaces the volume by the fusion of `frames` (one frame set; colour images are ignored).
  // kInvalidArgument for more than kMaxCameras frames, a frame without depth or with a mask of
  // another size, kOutOfRange for a
  // depth image of kMaxPixels or more (pixel indices are exact in float). Runs on `pool`;
  // one Fuse at a time. Allocates nothing once the buffers have grown to the scene.
  Status Fuse(std::span<const DepthFrameInput> frames, const Parallel& pool);
  static constexpr std::size_t kMaxCameras = 64;
  static constexpr std::int64_t kMaxPixels = std::int64_t{1} << 24;

  // For volumes built by other means (the occupancy volume, fusion/point_volume.hpp): Reset
  // empties the volume and makes room for `max_blocks`; AddBlock then appends the block at
  // `index` (each index once, at most max_blocks of them), whose tsdf the caller writes in full.
  // Find and marching cubes see the blocks at once; references stay valid until the next Reset or
  // Fuse.
  void Reset(std::size_t max_blocks);
  FrameTsdfBlock& AddBlock(BlockIndex index);

  std::size_t num_blocks() const { return num_blocks_; }
  // Block i, i < num_blocks(), valid until the next Fuse.
  const FrameTsdfBlock& block(std::size_t i) const { return blocks_[i]; }
  // The position of the block at `index` (block(Find(index)).index == index), or -1.
  std::int32_t Find(BlockIndex index) const;
  // Bytes held by blocks, per-camera depth and the index.
  std::size_t MemoryBytes() const;

 private:
  std::int32_t FindOrInsert(std::uint64_t key);

  TsdfConfig config_;
  FrameTsdfKernel kernel_ = FrameTsdfKernel::kAuto;
  std::vector<FrameTsdfBlock> blocks_;
  std::vector<std::uint64_t> cameras_;  // per block: bit c set = camera c's band touches it
  std::size_t num_blocks_ = 0;
  // Open addressing (linear probing) from BlockKey to block position; rebuilt per Fuse.
  std::vector<std::uint64_t> table_keys_;
  std::vector<std::int32_t> table_slots_;
  int table_bits_ = 0;
  // Per camera: depth in metres where a pixel updates voxels, its negative where it only carves
  // free space (masked out with carve_masked), 0 where it is ignored.
  std::vector<std::vector<float>> depth_m_;
  std::vector<std::vector<std::uint64_t>> chunk_keys_;
  std::vector<std::uint64_t> keys_, camera_keys_;
};

}  // namespace telemesh::fusion
