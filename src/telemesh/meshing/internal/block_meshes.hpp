// Internal to meshing: marching cubes into one mesh per block, for the block mesh store.
#pragma once

#include <cstdint>
#include <span>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::meshing::internal {

// Marching cubes over `list` (unique, every block in the volume), through the same passes
// as ExtractMesh; then for each i with keep[i] != 0, out[i] = the triangles of the cubes block
// list[i] owns (the cube at voxel v spans v..v+1), with its own copy of every vertex they use
// (vertices on edges that neighbours own are copied from them, bit-identical). A kept block's
// triangles are those ExtractMesh gives it when all its +x/+y/+z neighbours are listed.
void ExtractBlockMeshes(const fusion::TsdfVolume& volume, const Parallel& pool,
                        std::span<const fusion::BlockIndex> list,
                        std::span<const std::uint8_t> keep, const MarchingCubesConfig& config,
                        ExtractScratch& scratch, std::span<TriangleMesh> out);

}  // namespace telemesh::meshing::internal
