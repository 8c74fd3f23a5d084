#include "telemesh/harness/weld.hpp"

#include <array>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "telemesh/meshing/cleanup.hpp"

namespace telemesh::harness {
namespace {

using Cell = std::array<std::int64_t, 3>;

struct CellHash {
  std::size_t operator()(const Cell& k) const {
    return std::hash<std::int64_t>()(k[0] * 73856093 ^ k[1] * 19349663 ^ k[2] * 83492791);
  }
};

}  // namespace

TriangleMesh WeldPositions(const TriangleMesh& mesh, double tolerance_m) {
  // A grid of cells 16 tolerances wide: a position's tolerance box meets one cell, or two to eight
  // near a cell's faces; each cell chains the welded vertices that fall in it.
  const double cell = 16 * tolerance_m;
  std::unordered_map<Cell, std::uint32_t, CellHash> head;
  std::vector<std::uint32_t> next;  // per welded vertex: the next one of its cell, or kEnd
  constexpr std::uint32_t kEnd = ~0u;
  std::vector<std::uint32_t> remap(mesh.positions.size());
  TriangleMesh out;
  const auto cell_of = [cell](double v) { return static_cast<std::int64_t>(std::floor(v / cell)); };
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    const Eigen::Vector3d p = mesh.positions[i].cast<double>();
    Cell lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[static_cast<std::size_t>(a)] = cell_of(p[a] - tolerance_m);
      hi[static_cast<std::size_t>(a)] = cell_of(p[a] + tolerance_m);
    }
    std::uint32_t found = kEnd;
    for (std::int64_t x = lo[0]; x <= hi[0] && found == kEnd; ++x) {
      for (std::int64_t y = lo[1]; y <= hi[1] && found == kEnd; ++y) {
        for (std::int64_t z = lo[2]; z <= hi[2] && found == kEnd; ++z) {
          auto it = head.find({x, y, z});
          for (std::uint32_t w = it == head.end() ? kEnd : it->second; w != kEnd; w = next[w]) {
            const Eigen::Vector3d q = out.positions[w].cast<double>();
            if ((p - q).cwiseAbs().maxCoeff() <= tolerance_m) {
              found = w;
              break;
            }
          }
        }
      }
    }
    if (found == kEnd) {
      found = static_cast<std::uint32_t>(out.positions.size());
      out.positions.push_back(mesh.positions[i]);
      const Cell own = {cell_of(p.x()), cell_of(p.y()), cell_of(p.z())};
      auto [it, added] = head.emplace(own, found);
      next.push_back(added ? kEnd : it->second);
      it->second = found;
    }
    remap[i] = found;
  }
  out.triangles.reserve(mesh.triangles.size());
  for (Triangle t : mesh.triangles)
    out.triangles.push_back({remap[t[0]], remap[t[1]], remap[t[2]]});
  return out;
}

TriangleMesh CleanedCopy(const TriangleMesh& mesh, std::size_t min_component_triangles) {
  TriangleMesh out = WeldPositions(mesh, 1e-6);
  meshing::MeshScratch scratch;
  (void)meshing::RemoveSmallComponents(out, min_component_triangles, scratch);
  return out;
}

}  // namespace telemesh::harness
