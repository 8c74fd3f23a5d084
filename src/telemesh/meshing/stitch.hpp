// Closing the gap between the meshes of different cameras (the front/back gap seed 001 reports for
// its organized meshes): each boundary chain of one camera's part is zipped to the nearest boundary
// vertices of a higher-numbered camera's part — for a boundary edge a->b whose ends both find a
// partner (c_a, c_b) within the gap, the triangles (b, a, c_a) and, when the partners differ,
// (b, c_a, c_b) — so the bridge is one layer, oriented like the surfaces it joins, and adds no
// vertices.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "telemesh/core/geometry.hpp"

namespace telemesh::meshing {

struct StitchConfig {
  // Boundary vertices farther apart than this are not joined. On the studio (Kinect v2 front/back
  // at 2 m) 3 cm bridged little, 8 cm lifted whole-person completeness at 1 cm from 0.85 to 0.95.
  float max_gap_m = 0.08f;
  // A bridge triangle folding back over the surface it extends (normals more than about 110
  // degrees apart) is not made.
  float min_normal_cos = -0.35f;
};

// Buffers reused between frames.
struct StitchScratch {
  std::vector<std::uint32_t> start, half_to, half_tri;     // half-edges by origin (CSR)
  std::vector<std::uint32_t> boundary_next, boundary_tri;  // per vertex, kNone if not on a border
  std::vector<std::pair<std::uint64_t, std::uint32_t>> cells;  // (cell key, boundary vertex)
  std::vector<std::uint32_t> match;
  std::vector<Triangle> added;
};

// Needs mesh.source_camera (per vertex); does nothing without it. Returns the triangles added.
std::size_t StitchCameraBoundaries(TriangleMesh& mesh, const StitchConfig& config,
                                   StitchScratch& scratch);

// Half-edges (a -> b) with no twin (b -> a): the mesh's open border, for tests and reports.
std::size_t CountBoundaryEdges(const TriangleMesh& mesh, StitchScratch& scratch);

}  // namespace telemesh::meshing
