// Marching cubes (Lorensen & Cline 1987) over a sparse TSDF volume, with vertices shared between
// cubes and across block boundaries, so the mesh is watertight and indexed. The case table is
// generated from the cube's faces. On an ambiguous face (inside corners on a diagonal) the
// asymptotic decider (Nielson & Hamann 1991) picks the topology the bilinear interpolant of the
// face has — inside corners joined or apart — from the face's four values alone, so both cubes
// sharing the face agree: no cracks, and the face topology of the trilinear field. (Ambiguity in
// a cube's interior, MC33's tunnels, is not resolved: loops stay separate.)
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <unordered_map>
#include <vector>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fusion/frame_tsdf.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::meshing {

struct MarchingCubesConfig {
  float min_weight = 0.0f;  // a cube is meshed only if all 8 corners have weight > min_weight
  bool colors = true;       // interpolate voxel colours onto vertices
  bool normals = true;      // area-weighted vertex normals
  // Drop the vertices no triangle uses (at the edge of the observed region). A caller that compacts
  // the mesh itself afterwards (the capture pipeline's component removal) turns this off and saves
  // the serial pass.
  bool drop_unused_vertices = true;
  // false: every ambiguous face keeps its inside corners apart (one fixed rule, still crack-free)
  bool asymptotic_decider = true;
};

// Buffers of ExtractMesh, reused between calls (per-frame meshing allocates nothing once warm).
class ExtractScratch {
 public:
  ExtractScratch();
  ~ExtractScratch();
  ExtractScratch(ExtractScratch&&) noexcept;
  ExtractScratch& operator=(ExtractScratch&&) noexcept;

  struct Block;
  std::vector<fusion::BlockIndex> list;
  std::vector<std::unique_ptr<Block>> blocks;
  std::vector<std::int32_t> position;  // volume block -> list position, for listed blocks
  std::vector<std::uint32_t> remap;    // old -> new vertex, dropping vertices no triangle uses
};

// The mesh of the whole volume (blocks empty = every block), or of the listed blocks only (e.g. the
// dirty blocks Integrate returned) and their existing neighbours, so the listed region's surface is
// closed. Triangles face the positive (observed, free-space) side. Every vertex is used by a
// triangle, and no vertex lies on a voxel centre, so every triangle has non-zero area and (with
// config.normals) every vertex a unit normal.
TriangleMesh ExtractMesh(const fusion::TsdfVolume& volume, const Parallel& pool,
                         std::span<const fusion::BlockIndex> blocks = {},
                         const MarchingCubesConfig& config = {});
// The same into `mesh` (cleared), with buffers from `scratch`.
void ExtractMesh(const fusion::TsdfVolume& volume, const Parallel& pool,
                 std::span<const fusion::BlockIndex> blocks, const MarchingCubesConfig& config,
                 ExtractScratch& scratch, TriangleMesh& mesh);

// The mesh of a per-frame volume (fusion/frame_tsdf.hpp), every block, read in its own layout: a
// cube is meshed where all 8 corners are observed (min_weight and colors do not apply).
void ExtractMesh(const fusion::FrameTsdf& volume, const Parallel& pool,
                 const MarchingCubesConfig& config, ExtractScratch& scratch, TriangleMesh& mesh);

// The case table, exposed for tests: for each of the 256 corner-sign masks (bit i set = corner i
// inside, i.e. tsdf < 0; corner i is at offset (i & 1, (i >> 1) & 1, (i >> 2) & 1)), up to 12
// triangles as triples of edge ids (edge 4 a + k runs along axis a from the k-th corner whose bit a
// is 0), terminated by -1.
using McCase = std::array<std::int8_t, 37>;
// MarchingCubesTable() is the table with every ambiguous face's inside corners apart;
// MarchingCubesCase(mask, joined_faces) the case with the inside corners of the faces in
// `joined_faces` joined (bit 2 * axis + side: the face at offset `side` along `axis`; bits of faces
// that are not ambiguous are ignored).
const std::array<McCase, 256>& MarchingCubesTable();
const McCase& MarchingCubesCase(int mask, std::uint8_t joined_faces);
// The two corners of edge e.
std::array<int, 2> McEdgeCorners(int e);

}  // namespace telemesh::meshing
