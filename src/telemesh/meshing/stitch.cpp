#include "telemesh/meshing/stitch.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace telemesh::meshing {
namespace {

constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();

// Half-edges grouped by origin vertex (CSR): half_to[start[a] .. start[a + 1]) are the b of every
// a -> b, half_tri the triangle each belongs to.
void BuildHalfEdges(const TriangleMesh& mesh, StitchScratch& s) {
  const std::size_t n = mesh.num_vertices();
  s.start.assign(n + 1, 0);
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) ++s.start[t[static_cast<std::size_t>(k)] + 1];
  for (std::size_t i = 0; i < n; ++i) s.start[i + 1] += s.start[i];
  s.half_to.resize(s.start[n]);
  s.half_tri.resize(s.start[n]);
  s.boundary_next.assign(s.start.begin(), s.start.end() - 1);  // write cursors for now
  for (std::size_t ti = 0; ti < mesh.triangles.size(); ++ti) {
    const Triangle& t = mesh.triangles[ti];
    for (std::size_t k = 0; k < 3; ++k) {
      const std::uint32_t slot = s.boundary_next[t[k]]++;
      s.half_to[slot] = t[(k + 1) % 3];
      s.half_tri[slot] = static_cast<std::uint32_t>(ti);
    }
  }
}

bool HasHalfEdge(const StitchScratch& s, std::uint32_t a, std::uint32_t b) {
  for (std::uint32_t i = s.start[a]; i < s.start[a + 1]; ++i)
    if (s.half_to[i] == b) return true;
  return false;
}

// Cameras whose borders are zipped: the camera is the key's top 4 bits.
constexpr std::uint8_t kMaxCameras = 16;

// The grid cell of `p` offset by (dx, dy, dz), of camera `cam`: cam | x | y | z, 4 + 3 x 20 bits,
// so the cells of one camera along z are contiguous in key order.
std::uint64_t CellKey(std::uint8_t cam, const Eigen::Vector3f& p, float inv_cell, int dx, int dy,
                      int dz) {
  auto c = [&](float v, int d) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(v * inv_cell)) + d +
                                      (1 << 19)) &
           0xFFFFF;
  };
  return (std::uint64_t{cam} << 60) | (c(p.x(), dx) << 40) | (c(p.y(), dy) << 20) | c(p.z(), dz);
}

Eigen::Vector3f Normal(const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                       const Eigen::Vector3f& c) {
  return (b - a).cross(c - a).normalized();
}

}  // namespace

std::size_t CountBoundaryEdges(const TriangleMesh& mesh, StitchScratch& scratch) {
  BuildHalfEdges(mesh, scratch);
  std::size_t open = 0;
  for (std::uint32_t a = 0; a < mesh.num_vertices(); ++a)
    for (std::uint32_t i = scratch.start[a]; i < scratch.start[a + 1]; ++i)
      open += HasHalfEdge(scratch, scratch.half_to[i], a) ? 0 : 1;
  return open;
}

std::size_t StitchCameraBoundaries(TriangleMesh& mesh, const StitchConfig& config,
                                   StitchScratch& s) {
  const std::size_t n = mesh.num_vertices();
  if (mesh.source_camera.size() != n || n == 0 || config.max_gap_m <= 0) return 0;
  BuildHalfEdges(mesh, s);
  const std::vector<Eigen::Vector3f>& p = mesh.positions;
  const std::vector<std::uint8_t>& cam = mesh.source_camera;

  // The open border: for each vertex its outgoing boundary half-edge (the first, where a vertex
  // has several).
  s.boundary_next.assign(n, kNone);
  s.boundary_tri.assign(n, kNone);
  s.cells.clear();
  const float inv_cell = 1.0f / config.max_gap_m;
  std::uint8_t last_camera = 0;
  for (std::uint32_t a = 0; a < n; ++a) {
    for (std::uint32_t i = s.start[a]; i < s.start[a + 1]; ++i) {
      const std::uint32_t b = s.half_to[i];
      if (HasHalfEdge(s, b, a)) continue;
      if (s.boundary_next[a] == kNone) {
        s.boundary_next[a] = b;
        s.boundary_tri[a] = s.half_tri[i];
        if (cam[a] < kMaxCameras) {
          s.cells.emplace_back(CellKey(cam[a], p[a], inv_cell, 0, 0, 0), a);
          last_camera = std::max(last_camera, cam[a]);
        }
      }
    }
  }
  std::sort(s.cells.begin(), s.cells.end());

  // Each border vertex's nearest border vertex of a higher-numbered camera within the gap.
  s.match.assign(n, kNone);
  const float max_gap2 = config.max_gap_m * config.max_gap_m;
  for (const auto& [key, v] : s.cells) {
    float best = max_gap2;
    // Each higher camera's cells around p: 3 x 3 runs of 3 cells contiguous along z.
    for (auto other = static_cast<std::uint8_t>(cam[v] + 1); other <= last_camera; ++other) {
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy) {
          const std::uint64_t lo = CellKey(other, p[v], inv_cell, dx, dy, -1);
          const std::uint64_t hi = CellKey(other, p[v], inv_cell, dx, dy, 1);
          auto it = std::lower_bound(s.cells.begin(), s.cells.end(), std::make_pair(lo, 0u));
          for (; it != s.cells.end() && it->first <= hi; ++it) {
            const std::uint32_t u = it->second;
            const float d2 = (p[u] - p[v]).squaredNorm();
            if (d2 < best) {
              best = d2;
              s.match[v] = u;
            }
          }
        }
    }
  }

  // Zip: each border edge a -> b whose ends found partners on the same camera.
  s.added.clear();
  const float max_len2 = 2.25f * max_gap2;
  for (const auto& [key, a] : s.cells) {
    const std::uint32_t b = s.boundary_next[a];
    if (cam[b] != cam[a]) continue;
    const std::uint32_t ca = s.match[a], cb = s.match[b];
    if (ca == kNone || cb == kNone || cam[ca] != cam[cb]) continue;
    // The partners' border must run the other way (the two surfaces face the same side).
    if (s.boundary_next[ca] == cb) continue;
    const Triangle& t = mesh.triangles[s.boundary_tri[a]];
    const Eigen::Vector3f nt = Normal(p[t[0]], p[t[1]], p[t[2]]);
    const Eigen::Vector3f outward = (p[b] - p[a]).cross(nt);
    if ((p[ca] - p[a]).dot(outward) <= 0) continue;
    if ((p[ca] - p[b]).squaredNorm() > max_len2) continue;
    if (Normal(p[b], p[a], p[ca]).dot(nt) < config.min_normal_cos) continue;
    s.added.push_back({b, a, ca});
    if (ca != cb && (p[cb] - p[b]).squaredNorm() <= max_len2 &&
        Normal(p[b], p[ca], p[cb]).dot(nt) >= config.min_normal_cos) {
      s.added.push_back({b, ca, cb});
    }
  }
  mesh.triangles.insert(mesh.triangles.end(), s.added.begin(), s.added.end());
  return s.added.size();
}

}  // namespace telemesh::meshing
