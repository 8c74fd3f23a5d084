// Internal to fusion: the blocks a depth frame's truncation band touches, shared by TsdfVolume and
// FrameTsdf.
#pragma once

#include <cstdint>
#include <vector>

#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion::internal {

// The sorted, unique keys (BlockKey) of the blocks within the truncation band along the ray of
// every valid pixel the mask keeps (every stride-th pixel per axis), sampled at half a block.
// `chunk_keys` holds per-chunk buffers reused between calls.
void BandBlockKeys(const DepthFrameInput& frame, const TsdfConfig& config, const Parallel& pool,
                   std::vector<std::vector<std::uint64_t>>& chunk_keys,
                   std::vector<std::uint64_t>& keys);

// The block index of a key made by BlockKey.
BlockIndex IndexFromKey(std::uint64_t key);

// Kinect axial noise, Nguyen, Izadi, Lovell 2012, eq. 5, as a weight normalised to 1 at 1 m.
inline float DepthNoiseWeight(float z) {
  const float sigma = 0.0012f + 0.0019f * (z - 0.4f) * (z - 0.4f);
  constexpr float kSigmaAt1m = 0.0012f + 0.0019f * 0.36f;
  return (kSigmaAt1m * kSigmaAt1m) / (sigma * sigma);
}

}  // namespace telemesh::fusion::internal
