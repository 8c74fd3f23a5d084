// What every surface method's mesh goes through before texture and the codec: small connected
// components removed (sensor noise floating in front of the person), optional Taubin smoothing
// (Taubin 1995: shrink-free low-pass filter, removes the voxel staircase of occupancy meshes) and
// optional decimation to a triangle budget (meshoptimizer's quadric simplifier).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::meshing {

struct ComponentStats {
  std::size_t components = 0;          // before removal
  std::size_t removed_components = 0;  // components with fewer triangles than the limit
  std::size_t removed_triangles = 0;
  std::size_t unused_vertices = 0;  // vertices no triangle uses (dropped with the small components)
};

// Reusable buffers for the functions below, so a per-frame mesh clean-up allocates nothing once
// warm. One scratch per thread.
struct MeshScratch {
  std::vector<std::uint32_t> parent;   // union-find over vertices
  std::vector<std::uint32_t> count;    // triangles per component root
  std::vector<std::uint32_t> remap;    // old vertex -> new vertex
  std::vector<std::uint32_t> offsets;  // CSR vertex adjacency
  std::vector<std::uint32_t> neighbours;
  std::vector<Eigen::Vector3f> delta;  // smoothing displacement
  std::vector<std::uint32_t> indices;  // flat index buffers for meshoptimizer
  std::vector<std::uint32_t> simplified;
  std::vector<Eigen::Vector3f> normal_sums;  // telemesh::ComputeVertexNormals' per-part sums
};

// Removes every connected component (triangles connected through shared vertices) with fewer than
// `min_triangles` triangles, and the vertices only they used.
ComponentStats RemoveSmallComponents(TriangleMesh& mesh, std::size_t min_triangles,
                                     MeshScratch& scratch);
// Its two steps: FindComponents labels the components in `scratch` and counts them (it reads the
// mesh only, so other work on the mesh's attributes may run beside it); DropSmallComponents then
// removes those under the limit, with their vertices.
ComponentStats FindComponents(const TriangleMesh& mesh, std::size_t min_triangles,
                              MeshScratch& scratch);
ComponentStats DropSmallComponents(TriangleMesh& mesh, std::size_t min_triangles,
                                   ComponentStats found, MeshScratch& scratch);

// Drops vertices no triangle uses, keeping every per-vertex attribute aligned. Returns how many.
std::size_t RemoveUnreferencedVertices(TriangleMesh& mesh, MeshScratch& scratch);

struct TaubinConfig {
  int iterations = 5;   // each is one lambda step and one mu step
  float lambda = 0.5f;  // 0 < lambda < -mu
  float mu = -0.53f;    // pass-band k_PB = 1/lambda + 1/mu = 0.113
};

// Taubin lambda|mu smoothing with uniform (umbrella) weights; boundary vertices move along with the
// rest. Recomputes vertex normals when the mesh has them.
void TaubinSmooth(TriangleMesh& mesh, const TaubinConfig& config, MeshScratch& scratch);

struct DecimateConfig {
  std::size_t target_triangles = 0;  // 0 = leave the mesh alone
  float max_error = 0.01f;           // relative to the mesh extent (meshoptimizer's target_error)
  bool lock_border = true;           // keep open boundaries where they are (stitching needs them)
  // Vertex clustering (meshopt_simplifySloppy) instead of edge collapse: several times faster,
  // ignores topology and borders; for live streams of small tiers.
  bool sloppy = false;
};

// Quadric edge-collapse simplification (or, sloppy, vertex clustering) toward `target_triangles`
// (meshoptimizer), then drops the vertices it orphaned. Returns the triangle count reached (above
// the target when max_error stops it first).
std::size_t Decimate(TriangleMesh& mesh, const DecimateConfig& config, MeshScratch& scratch);

}  // namespace telemesh::meshing
