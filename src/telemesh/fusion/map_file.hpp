// A scan's map on disk, to rebuild or resume it later: the TSDF blocks (with colour), the voxel
// size and truncation they were fused with, and the last camera pose (docs/formats.md, "Map
// files"). Saving also writes the blocks a BlockSwap holds on disk, without loading them.
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/fusion/block_swap.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion {

struct MapInfo {
  float voxel_m = 0;
  float truncation_m = 0;
  bool color = false;
  std::uint64_t blocks = 0;
  std::uint64_t frames = 0;                     // frames fused into it (informative)
  std::optional<Transform3d> T_world_cam_last;  // where the scan that wrote it ended
};

// Writes `volume`'s blocks and, if given, every block `swapped` holds, to `path` (through a
// temporary file renamed at the end, so a failed save leaves an existing map intact). `info`'s
// frames and pose are stored; its voxel size, truncation, colour and count come from the volume.
Status SaveMap(const std::filesystem::path& path, const TsdfVolume& volume, BlockSwap* swapped,
               const MapInfo& info);

struct LoadedMap {
  TsdfVolume volume;
  MapInfo info;
};
// Reads a map saved by SaveMap into a volume configured as `config` with the file's voxel size and
// truncation. kCorrupt / kUnsupported naming the file, the field or block and the value.
Expected<LoadedMap> LoadMap(const std::filesystem::path& path, const TsdfConfig& config = {});
// As LoadMap, from an open stream; `name` is used in errors (for fuzzing from memory).
Expected<LoadedMap> ReadMap(std::FILE* file, const std::string& name, const TsdfConfig& config);

}  // namespace telemesh::fusion
