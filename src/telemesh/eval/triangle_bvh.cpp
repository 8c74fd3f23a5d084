#include "telemesh/eval/triangle_bvh.hpp"

#include <algorithm>
#include <limits>
#include <numeric>

namespace telemesh::eval {
namespace {

constexpr std::uint32_t kLeafSize = 4;

float BoxDistanceSquared(const Eigen::Vector3f& p, const Eigen::Vector3f& lo,
                         const Eigen::Vector3f& hi) {
  const Eigen::Vector3f d = (lo - p).cwiseMax(p - hi).cwiseMax(0.0f);
  return d.squaredNorm();
}

}  // namespace

Eigen::Vector3f ClosestPointOnTriangle(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                                       const Eigen::Vector3f& b, const Eigen::Vector3f& c) {
  // Voronoi regions of the vertices, then the edges, then the face (Ericson 5.1.5).
  const Eigen::Vector3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3f bp = p - b;
  const float d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const float denom = d1 - d3;
    return denom > 0 ? Eigen::Vector3f(a + (d1 / denom) * ab) : a;
  }
  const Eigen::Vector3f cp = p - c;
  const float d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const float denom = d2 - d6;
    return denom > 0 ? Eigen::Vector3f(a + (d2 / denom) * ac) : a;
  }
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const float denom = (d4 - d3) + (d5 - d6);
    return denom > 0 ? Eigen::Vector3f(b + ((d4 - d3) / denom) * (c - b)) : b;
  }
  const float sum = va + vb + vc;
  if (!(sum > 0)) {
    // Degenerate triangle (collinear corners): the closest of its three edges.
    auto on_segment = [&](const Eigen::Vector3f& s, const Eigen::Vector3f& e) {
      const Eigen::Vector3f se = e - s;
      const float len2 = se.squaredNorm();
      const float t = len2 > 0 ? std::clamp((p - s).dot(se) / len2, 0.0f, 1.0f) : 0.0f;
      return Eigen::Vector3f(s + t * se);
    };
    Eigen::Vector3f best = on_segment(a, b);
    for (const Eigen::Vector3f& q : {on_segment(b, c), on_segment(c, a)}) {
      if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
    }
    return best;
  }
  const float denom = 1.0f / sum;
  return a + ab * (vb * denom) + ac * (vc * denom);
}

TriangleBvh::TriangleBvh(const TriangleMesh& mesh) {
  tris_.reserve(mesh.triangles.size());
  std::vector<Eigen::Vector3f> centroids;
  centroids.reserve(mesh.triangles.size());
  for (std::uint32_t i = 0; i < mesh.triangles.size(); ++i) {
    const Triangle& t = mesh.triangles[i];
    Tri tri{mesh.positions[t[0]], mesh.positions[t[1]], mesh.positions[t[2]], i};
    centroids.push_back((tri.a + tri.b + tri.c) / 3.0f);
    tris_.push_back(tri);
  }
  if (tris_.empty()) return;
  nodes_.reserve(2 * tris_.size() / kLeafSize + 2);
  nodes_.push_back({});
  Build(0, static_cast<std::uint32_t>(tris_.size()), centroids);
}

// Top-down build, splitting at the median centroid along the box's longest axis.
std::uint32_t TriangleBvh::Build(std::uint32_t begin, std::uint32_t end,
                                 std::vector<Eigen::Vector3f>& centroids) {
  // Node 0 was pushed by the caller for the root; children are pushed in pairs.
  struct Item {
    std::uint32_t node, begin, end;
  };
  std::vector<Item> stack{{0, begin, end}};
  std::vector<std::uint32_t> order;
  while (!stack.empty()) {
    const Item it = stack.back();
    stack.pop_back();
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
    Eigen::Vector3f hi = Eigen::Vector3f::Constant(std::numeric_limits<float>::lowest());
    Eigen::Vector3f clo = lo, chi = hi;
    for (std::uint32_t i = it.begin; i < it.end; ++i) {
      const Tri& t = tris_[i];
      lo = lo.cwiseMin(t.a).cwiseMin(t.b).cwiseMin(t.c);
      hi = hi.cwiseMax(t.a).cwiseMax(t.b).cwiseMax(t.c);
      clo = clo.cwiseMin(centroids[i]);
      chi = chi.cwiseMax(centroids[i]);
    }
    Node& node = nodes_[it.node];
    node.lo = lo;
    node.hi = hi;
    const std::uint32_t n = it.end - it.begin;
    int axis = 0;
    const Eigen::Vector3f ext = chi - clo;
    if (ext.y() > ext[axis]) axis = 1;
    if (ext.z() > ext[axis]) axis = 2;
    if (n <= kLeafSize || ext[axis] <= 0) {
      node.first = it.begin;
      node.count = n;
      continue;
    }
    const std::uint32_t mid = it.begin + n / 2;
    // Partition triangles and their centroids together through an index permutation.
    order.resize(n);
    std::iota(order.begin(), order.end(), it.begin);
    std::nth_element(
        order.begin(), order.begin() + (mid - it.begin), order.end(),
        [&](std::uint32_t x, std::uint32_t y) { return centroids[x][axis] < centroids[y][axis]; });
    std::vector<Tri> tris_tmp(n);
    std::vector<Eigen::Vector3f> cen_tmp(n);
    for (std::uint32_t k = 0; k < n; ++k) {
      tris_tmp[k] = tris_[order[k]];
      cen_tmp[k] = centroids[order[k]];
    }
    std::copy(tris_tmp.begin(), tris_tmp.end(), tris_.begin() + it.begin);
    std::copy(cen_tmp.begin(), cen_tmp.end(), centroids.begin() + it.begin);
    const auto left = static_cast<std::uint32_t>(nodes_.size());
    nodes_[it.node].first = left;
    nodes_[it.node].count = 0;
    nodes_.push_back({});
    nodes_.push_back({});
    stack.push_back({left, it.begin, mid});
    stack.push_back({left + 1, mid, it.end});
  }
  return 0;
}

ClosestPoint TriangleBvh::Closest(const Eigen::Vector3f& p) const {
  return ClosestWithin(p, std::numeric_limits<float>::infinity());
}

ClosestPoint TriangleBvh::ClosestWithin(const Eigen::Vector3f& p, float max_distance) const {
  ClosestPoint best;
  float best_d2 = max_distance == std::numeric_limits<float>::infinity()
                      ? std::numeric_limits<float>::infinity()
                      : max_distance * max_distance;
  best.distance = max_distance;
  std::uint32_t stack[64];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (BoxDistanceSquared(p, node.lo, node.hi) >= best_d2) continue;
    if (node.count > 0) {
      for (std::uint32_t i = node.first; i < node.first + node.count; ++i) {
        const Tri& t = tris_[i];
        const Eigen::Vector3f q = ClosestPointOnTriangle(p, t.a, t.b, t.c);
        const float d2 = (q - p).squaredNorm();
        if (d2 < best_d2) {
          best_d2 = d2;
          best.point = q;
          best.triangle = t.id;
        }
      }
      continue;
    }
    // Visit the nearer child first so the bound tightens sooner.
    const std::uint32_t l = node.first, r = node.first + 1;
    const float dl = BoxDistanceSquared(p, nodes_[l].lo, nodes_[l].hi);
    const float dr = BoxDistanceSquared(p, nodes_[r].lo, nodes_[r].hi);
    if (dl < dr) {
      if (dr < best_d2) stack[top++] = r;
      if (dl < best_d2) stack[top++] = l;
    } else {
      if (dl < best_d2) stack[top++] = l;
      if (dr < best_d2) stack[top++] = r;
    }
  }
  if (best_d2 < std::numeric_limits<float>::infinity() &&
      (max_distance == std::numeric_limits<float>::infinity() ||
       best_d2 < max_distance * max_distance)) {
    best.distance = std::sqrt(best_d2);
  }
  return best;
}

}  // namespace telemesh::eval
