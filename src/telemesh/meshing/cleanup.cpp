#include "telemesh/meshing/cleanup.hpp"

#include <algorithm>
#include <limits>

#include <meshoptimizer.h>

namespace telemesh::meshing {
namespace {

constexpr std::uint32_t kUnused = std::numeric_limits<std::uint32_t>::max();

template <typename T>
void CompactAttribute(std::vector<T>& values, const std::vector<std::uint32_t>& remap) {
  if (values.empty()) return;
  for (std::size_t v = 0; v < remap.size(); ++v) {
    if (remap[v] != kUnused) values[remap[v]] = values[v];  // remap[v] <= v: safe in place
  }
}

// Unique neighbours of every vertex, as CSR (offsets has num_vertices + 1 entries).
void BuildAdjacency(const TriangleMesh& mesh, MeshScratch& s) {
  const std::size_t n = mesh.num_vertices();
  s.offsets.assign(n + 1, 0);
  for (const Triangle& t : mesh.triangles) {
    for (std::uint32_t v : t) s.offsets[v + 1] += 2;
  }
  for (std::size_t v = 0; v < n; ++v) s.offsets[v + 1] += s.offsets[v];
  s.neighbours.resize(s.offsets[n]);
  s.count.assign(s.offsets.begin(), s.offsets.end() - 1);  // fill cursor per vertex
  for (const Triangle& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = t[static_cast<std::size_t>(k)];
      s.neighbours[s.count[v]++] = t[static_cast<std::size_t>((k + 1) % 3)];
      s.neighbours[s.count[v]++] = t[static_cast<std::size_t>((k + 2) % 3)];
    }
  }
  // Sort and de-duplicate each list, compacting the CSR in place.
  std::uint32_t write = 0;
  for (std::size_t v = 0; v < n; ++v) {
    auto first = s.neighbours.begin() + s.offsets[v];
    auto last = s.neighbours.begin() + s.offsets[v + 1];
    std::sort(first, last);
    auto end = std::unique(first, last);
    s.offsets[v] = write;
    for (auto it = first; it != end; ++it) s.neighbours[write++] = *it;
  }
  s.offsets[n] = write;
  s.neighbours.resize(write);
}

void SmoothStep(TriangleMesh& mesh, float factor, MeshScratch& s) {
  const std::size_t n = mesh.num_vertices();
  for (std::size_t v = 0; v < n; ++v) {
    const std::uint32_t begin = s.offsets[v], end = s.offsets[v + 1];
    if (begin == end) {
      s.delta[v].setZero();
      continue;
    }
    Eigen::Vector3f mean = Eigen::Vector3f::Zero();
    for (std::uint32_t k = begin; k < end; ++k) mean += mesh.positions[s.neighbours[k]];
    s.delta[v] = mean / static_cast<float>(end - begin) - mesh.positions[v];
  }
  for (std::size_t v = 0; v < n; ++v) mesh.positions[v] += factor * s.delta[v];
}

}  // namespace

std::size_t RemoveUnreferencedVertices(TriangleMesh& mesh, MeshScratch& s) {
  const std::size_t n = mesh.num_vertices();
  s.remap.assign(n, kUnused);
  for (const Triangle& t : mesh.triangles) {
    for (std::uint32_t v : t) s.remap[v] = 0;
  }
  std::uint32_t next = 0;
  for (std::size_t v = 0; v < n; ++v) {
    if (s.remap[v] != kUnused) s.remap[v] = next++;
  }
  if (next == n) return 0;
  CompactAttribute(mesh.positions, s.remap);
  CompactAttribute(mesh.normals, s.remap);
  CompactAttribute(mesh.colors, s.remap);
  CompactAttribute(mesh.uvs, s.remap);
  CompactAttribute(mesh.source_camera, s.remap);
  mesh.positions.resize(next);
  if (!mesh.normals.empty()) mesh.normals.resize(next);
  if (!mesh.colors.empty()) mesh.colors.resize(next);
  if (!mesh.uvs.empty()) mesh.uvs.resize(next);
  if (!mesh.source_camera.empty()) mesh.source_camera.resize(next);
  for (Triangle& t : mesh.triangles) {
    for (std::uint32_t& v : t) v = s.remap[v];
  }
  return n - next;
}

ComponentStats FindComponents(const TriangleMesh& mesh, std::size_t min_triangles, MeshScratch& s) {
  ComponentStats stats;
  const std::size_t n = mesh.num_vertices();
  s.parent.resize(n);
  std::uint32_t* const parent = s.parent.data();
  for (std::size_t v = 0; v < n; ++v) parent[v] = static_cast<std::uint32_t>(v);
  const auto root = [parent](std::uint32_t v) {
    while (parent[v] != v) {
      parent[v] = parent[parent[v]];  // path halving
      v = parent[v];
    }
    return v;
  };
  for (const Triangle& t : mesh.triangles) {
    // The triangle's three roots joined under the smallest (parent[v] <= v stays true).
    const std::uint32_t a = root(t[0]), b = root(t[1]), c = root(t[2]);
    const std::uint32_t m = std::min({a, b, c});
    parent[a] = m;
    parent[b] = m;
    parent[c] = m;
  }
  // Joining keeps parent[v] <= v, so one pass in vertex order leaves every vertex pointing at its
  // root (its parent's entry is final by then): no root search per triangle below.
  for (std::size_t v = 0; v < n; ++v) s.parent[v] = s.parent[s.parent[v]];
  s.count.assign(n, 0);
  for (const Triangle& t : mesh.triangles) ++s.count[s.parent[t[0]]];
  for (std::size_t v = 0; v < n; ++v) {
    if (s.parent[v] != v) continue;
    if (s.count[v] > 0) {
      ++stats.components;
      if (s.count[v] < min_triangles) ++stats.removed_components;
    } else {
      ++stats.unused_vertices;  // a root that no triangle joined
    }
  }
  return stats;
}

ComponentStats DropSmallComponents(TriangleMesh& mesh, std::size_t min_triangles,
                                   ComponentStats stats, MeshScratch& s) {
  if (stats.removed_components == 0 && stats.unused_vertices == 0) return stats;
  std::size_t write = 0;
  for (const Triangle& t : mesh.triangles) {
    if (s.count[s.parent[t[0]]] >= min_triangles) mesh.triangles[write++] = t;
  }
  stats.removed_triangles = mesh.triangles.size() - write;
  mesh.triangles.resize(write);
  RemoveUnreferencedVertices(mesh, s);
  return stats;
}

ComponentStats RemoveSmallComponents(TriangleMesh& mesh, std::size_t min_triangles,
                                     MeshScratch& s) {
  return DropSmallComponents(mesh, min_triangles, FindComponents(mesh, min_triangles, s), s);
}

void TaubinSmooth(TriangleMesh& mesh, const TaubinConfig& config, MeshScratch& s) {
  if (mesh.empty() || config.iterations <= 0) return;
  BuildAdjacency(mesh, s);
  s.delta.resize(mesh.num_vertices());
  for (int i = 0; i < config.iterations; ++i) {
    SmoothStep(mesh, config.lambda, s);
    SmoothStep(mesh, config.mu, s);
  }
  if (!mesh.normals.empty()) mesh.ComputeVertexNormals();
}

std::size_t Decimate(TriangleMesh& mesh, const DecimateConfig& config, MeshScratch& s) {
  if (config.target_triangles == 0 || mesh.num_triangles() <= config.target_triangles) {
    return mesh.num_triangles();
  }
  s.indices.resize(mesh.num_triangles() * 3);
  for (std::size_t t = 0; t < mesh.num_triangles(); ++t) {
    for (std::size_t k = 0; k < 3; ++k) s.indices[3 * t + k] = mesh.triangles[t][k];
  }
  s.simplified.resize(s.indices.size());
  float error = 0;
  const std::size_t kept =
      config.sloppy
          ? meshopt_simplifySloppy(s.simplified.data(), s.indices.data(), s.indices.size(),
                                   mesh.positions[0].data(), mesh.num_vertices(),
                                   sizeof(Eigen::Vector3f), config.target_triangles * 3,
                                   config.max_error, &error)
          : meshopt_simplify(
                s.simplified.data(), s.indices.data(), s.indices.size(), mesh.positions[0].data(),
                mesh.num_vertices(), sizeof(Eigen::Vector3f), config.target_triangles * 3,
                config.max_error,
                config.lock_border ? static_cast<unsigned>(meshopt_SimplifyLockBorder) : 0u,
                &error);
  mesh.triangles.resize(kept / 3);
  for (std::size_t t = 0; t < kept / 3; ++t) {
    mesh.triangles[t] = {s.simplified[3 * t], s.simplified[3 * t + 1], s.simplified[3 * t + 2]};
  }
  RemoveUnreferencedVertices(mesh, s);
  if (!mesh.normals.empty()) mesh.ComputeVertexNormals();
  return mesh.num_triangles();
}

}  // namespace telemesh::meshing
