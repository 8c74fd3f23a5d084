// Peers' meshes prepared for scoring like ours: PCL's marching cubes gives every triangle its own
// three vertices, so equal positions are welded first, then our clean-up's first step (components
// under CleanupConfig::min_component_triangles go) is applied, so that both are scored after the
// same post-processing (stray pixels at a silhouette otherwise leave fragments metres away that our
// pipeline drops).
#pragma once

#include <cstddef>

#include "telemesh/core/geometry.hpp"

namespace telemesh::harness {

// Merges vertices whose positions differ by at most `tolerance_m` on every axis into the first of
// them (in vertex order) and points the triangles at it; other attributes are dropped. Triangles
// are kept as they are, even where two corners merged.
TriangleMesh WeldPositions(const TriangleMesh& mesh, double tolerance_m = 1e-6);

// WeldPositions (1 µm), then the components with fewer than `min_component_triangles` triangles
// (triangles connected through shared vertices) removed with their vertices.
TriangleMesh CleanedCopy(const TriangleMesh& mesh, std::size_t min_component_triangles = 50);

}  // namespace telemesh::harness
