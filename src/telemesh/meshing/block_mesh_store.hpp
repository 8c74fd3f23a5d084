// Incremental meshing of a growing TSDF map: one mesh per block, re-meshed only where an
// integration changed the volume (its dirty blocks, fusion/tsdf_volume.hpp), with a version per
// block so that a streamer can send block deltas (added, changed, removed block meshes) instead of
// the whole mesh (as nvblox's mesh streamer does).
#pragma once

#include <cstdint>
#include <span>
#include <unordered_map>
#include <vector>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::meshing {

// A block's mesh: the triangles of the marching cubes the block owns (the cube at voxel v spans
// voxels v..v+1, so a block owns the cubes reaching into its +x/+y/+z neighbours), with its own
// copy of each vertex they use (vertices on a seam are in both blocks' meshes, bit-identical).
struct BlockMesh {
  fusion::BlockIndex index;
  std::uint64_t version = 0;  // the store's update count when this mesh last changed
  TriangleMesh mesh;
};

// What an Update changed, each list sorted.
struct BlockMeshDelta {
  std::vector<fusion::BlockIndex> added, changed, removed;
  bool empty() const { return added.empty() && changed.empty() && removed.empty(); }
};

class BlockMeshStore {
 public:
  // config.drop_unused_vertices does not apply (a block mesh holds only the vertices it uses).
  explicit BlockMeshStore(const MarchingCubesConfig& config = {});

  // Re-meshes the blocks whose cubes read a voxel of `dirty` (the blocks Integrate returned): each
  // dirty block and its -x/-y/-z neighbours. A block whose mesh became empty is removed; a mesh
  // that came out the same as before keeps its version. Runs on `pool`; one Update at a time.
  BlockMeshDelta Update(const fusion::TsdfVolume& volume, std::span<const fusion::BlockIndex> dirty,
                        const Parallel& pool);

  std::uint64_t version() const { return version_; }  // number of Updates that changed something
  std::size_t size() const { return meshes_.size(); }
  // The mesh of the block at `index`, or nullptr when it has none.
  const BlockMesh* Find(fusion::BlockIndex index) const;
  // Every block mesh, in block order (BlockIndex's ordering).
  std::vector<const BlockMesh*> Meshes() const;
  // The whole mesh: every block's mesh appended in block order (seam vertices appear once per
  // block). Its triangles are those ExtractMesh gives for the whole volume.
  TriangleMesh Assemble() const;
  void Clear();

 private:
  MarchingCubesConfig config_;
  std::uint64_t version_ = 0;
  std::unordered_map<std::uint64_t, BlockMesh> meshes_;  // by BlockKey
  // Reused between updates.
  ExtractScratch scratch_;
  std::vector<fusion::BlockIndex> list_;
  std::vector<std::uint8_t> keep_, flags_;
  std::vector<TriangleMesh> out_;
};

}  // namespace telemesh::meshing
