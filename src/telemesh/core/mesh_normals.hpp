// Vertex normals on a pool: the parallel form of TriangleMesh::ComputeVertexNormals, running the
// same per-triangle kernel (core/geometry.cpp).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh {

// TriangleMesh::ComputeVertexNormals on `pool` (area-weighted unit normals; zero for a vertex no
// triangle of non-zero area uses): the triangles in one contiguous part per thread, each summing
// into its own buffer (`sums`, reused between calls: (threads - 1) * vertices entries), then the
// parts added in order and normalized per vertex. Small meshes and one thread take the serial
// path. Equal to the serial one but for float rounding (the sums are grouped differently).
void ComputeVertexNormals(TriangleMesh& mesh, const Parallel& pool,
                          std::vector<Eigen::Vector3f>& sums);

}  // namespace telemesh
