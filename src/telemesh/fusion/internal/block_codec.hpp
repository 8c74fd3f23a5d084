// One TSDF block as bytes, shared by the swap file (fusion/block_swap.hpp) and the map file
// (fusion/map_file.hpp): a zstd frame of magic "TBLK", flags (bit 0: colours follow), the block
// index (3 x int32), tsdf and weight (512 floats each), then 512 RGB colours. Little-endian hosts
// only (the project's targets).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion::internal {

// Reused buffers of one encoder/decoder.
struct BlockCodecScratch {
  std::vector<std::uint8_t> raw, packed;
};

// Compresses block `id` of `volume` (with its colours when the volume has them) into
// scratch.packed; returns its size. kInternal if zstd fails.
Expected<std::size_t> PackBlock(const TsdfVolume& volume, std::size_t id, int zstd_level,
                                BlockCodecScratch& scratch);

// Decodes `packed` and stores the block into `volume` (allocating it; a volume without colours
// gains the channel if the block has them, and a block without them gets black in a volume with
// colours). `want`: the index the block must have, when known. The error (kCorrupt) says what is
// wrong, without a file name: callers prefix their own. kInvalidArgument if the volume holds that
// block already.
Expected<BlockIndex> UnpackBlock(std::span<const std::uint8_t> packed,
                                 const std::optional<BlockIndex>& want, TsdfVolume& volume,
                                 BlockCodecScratch& scratch);

// The largest packed size of a block (a bound for readers checking lengths).
std::size_t MaxPackedBlockBytes();

}  // namespace telemesh::fusion::internal
