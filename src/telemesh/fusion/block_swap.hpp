// Bounded memory for a growing map: blocks far from the camera are compressed (zstd) into a file
// and dropped from the volume, and loaded back, bit-identical, when the camera returns.
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <span>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/fusion/internal/block_codec.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion {

// A store of swapped-out blocks in one file (an append-only pack of zstd frames, indexed in
// memory; the file is scratch space for this process, not a format to keep). Not thread-safe; one
// call at a time, with no Integrate running on the same volume.
class BlockSwap {
 public:
  // Creates (or truncates) the pack file at `path`; kIo naming the path when it cannot.
  static Expected<BlockSwap> Create(const std::filesystem::path& path, int zstd_level = 1);
  BlockSwap(BlockSwap&&) noexcept;
  BlockSwap& operator=(BlockSwap&&) noexcept;
  ~BlockSwap();

  // Moves every block of `volume` whose centre is farther than radius_m from centre_world into
  // the file (with its colours when the volume has them). Returns how many moved.
  Expected<std::size_t> SwapOut(TsdfVolume& volume, const Eigen::Vector3f& centre_world,
                                float radius_m);
  // Loads back every stored block whose centre is within radius_m of centre_world. Call it before
  // integrating a frame there (with radius_m at least the frame's max depth plus truncation and a
  // block diagonal), so a block is never started afresh while its observations are on disk; a
  // block the volume holds already is an error. kCorrupt naming the file and block when the bytes
  // read back do not decode to a block. Returns how many loaded.
  Expected<std::size_t> SwapIn(TsdfVolume& volume, const Eigen::Vector3f& centre_world,
                               float radius_m);

  // Calls `visit` with each stored block's packed bytes (fusion/internal/block_codec.hpp), in
  // BlockKey order, without loading them into a volume (for saving a map that is partly on disk).
  Status ForEachStored(const std::function<Status(std::span<const std::uint8_t> packed)>& visit);

  std::size_t stored_blocks() const { return index_.size(); }
  std::uint64_t file_bytes() const { return end_; }

 private:
  struct Entry {
    std::uint64_t offset = 0;
    std::uint32_t bytes = 0;
  };
  BlockSwap(std::filesystem::path path, std::FILE* file, int level);

  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
  int level_ = 1;
  std::uint64_t end_ = 0;                           // bytes written
  std::unordered_map<std::uint64_t, Entry> index_;  // by BlockKey
  internal::BlockCodecScratch scratch_;
};

}  // namespace telemesh::fusion
