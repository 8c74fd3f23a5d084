// Marching cubes (Lorensen & Cline 1987) over a sparse TSDF volume, with vertices shared between
// cubes and across block boundaries, so the mesh is watertight and indexed. The case table is
// generated from the cube's faces with one rule for ambiguous faces (inside corners are kept
// apart), applied identically by both cubes that share a face — so no cracks appear where the
// classic table would leave them.
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::meshing {

struct MarchingCubesConfig {
  float min_weight = 0.0f;  // a cube is meshed only if all 8 corners have weight > min_weight
  bool colors = true;       // interpolate voxel colours onto vertices
  bool normals = true;      // area-weighted vertex normals
};

// The mesh of the whole volume (blocks empty = every block), or of the listed blocks only (e.g. the
// dirty blocks Integrate returned) and their existing neighbours, so the listed region's surface is
// closed. Triangles face the positive (observed, free-space) side.
TriangleMesh ExtractMesh(const fusion::TsdfVolume& volume, const Parallel& pool,
                         std::span<const fusion::BlockIndex> blocks = {},
                         const MarchingCubesConfig& config = {});

// The case table, exposed for tests: for each of the 256 corner-sign masks (bit i set = corner i
// inside, i.e. tsdf < 0; corner i is at offset (i & 1, (i >> 1) & 1, (i >> 2) & 1)), up to 12
// triangles as triples of edge ids (edge 4 a + k runs along axis a from the k-th corner whose bit a
// is 0), terminated by -1.
using McCase = std::array<std::int8_t, 37>;
const std::array<McCase, 256>& MarchingCubesTable();
// The two corners of edge e.
std::array<int, 2> McEdgeCorners(int e);

}  // namespace telemesh::meshing
