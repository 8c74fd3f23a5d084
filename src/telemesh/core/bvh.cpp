#include "telemesh/core/bvh.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace telemesh {
namespace {

using Eigen::Vector3f;

constexpr int kBins = 12;
constexpr int kLeafMax = 4;
// Below this depth nodes split by the SAH; deeper ones (only on pathological inputs) at the median,
// which bounds the depth by kMaxSahDepth + 32 and so the traversal stacks below.
constexpr int kMaxSahDepth = 64;
constexpr int kStackSize = 128;
// Barycentric slack: a ray through a shared edge or vertex must not slip between the two triangles
// (float rounding can put it just outside both); the nearer of any overlapping hits wins.
constexpr float kEdgeTol = 1e-6f;
constexpr float kInf = std::numeric_limits<float>::infinity();

float HalfArea(const Aabb& b) {
  if (b.Empty()) return 0.0f;
  const Vector3f d = b.max - b.min;
  return d.x() * d.y() + d.y() * d.z() + d.z() * d.x();
}

struct BuildItem {
  Aabb box;
  Vector3f centroid;
  std::uint32_t id;
};

// Squared distance from p to the box [lo, hi] (0 inside).
template <class Node>
float BoxDistanceSquared(const Vector3f& p, const Node& n) {
  float d2 = 0.0f;
  for (int k = 0; k < 3; ++k) {
    const float d = std::max({n.lo[k] - p[k], p[k] - n.hi[k], 0.0f});
    d2 += d * d;
  }
  return d2;
}

}  // namespace

Vector3f ClosestPointOnTriangle(const Vector3f& p, const Vector3f& a, const Vector3f& b,
                                const Vector3f& c) {
  // Voronoi regions of the vertices, then the edges, then the face (Ericson 5.1.5).
  const Vector3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vector3f bp = p - b;
  const float d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const float denom = d1 - d3;
    return denom > 0 ? Vector3f(a + (d1 / denom) * ab) : a;
  }
  const Vector3f cp = p - c;
  const float d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const float denom = d2 - d6;
    return denom > 0 ? Vector3f(a + (d2 / denom) * ac) : a;
  }
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const float denom = (d4 - d3) + (d5 - d6);
    return denom > 0 ? Vector3f(b + ((d4 - d3) / denom) * (c - b)) : b;
  }
  const float sum = va + vb + vc;
  if (!(sum > 0)) {
    // Degenerate triangle (collinear corners): the closest of its three edges.
    auto on_segment = [&](const Vector3f& s, const Vector3f& e) {
      const Vector3f se = e - s;
      const float len2 = se.squaredNorm();
      const float t = len2 > 0 ? std::clamp((p - s).dot(se) / len2, 0.0f, 1.0f) : 0.0f;
      return Vector3f(s + t * se);
    };
    Vector3f best = on_segment(a, b);
    for (const Vector3f& q : {on_segment(b, c), on_segment(c, a)}) {
      if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
    }
    return best;
  }
  const float denom = 1.0f / sum;
  return a + ab * (vb * denom) + ac * (vc * denom);
}

void TriangleBvh::Build(std::span<const Vector3f> positions, std::span<const Triangle> triangles) {
  const std::size_t n = triangles.size();
  nodes_.clear();
  tris_.clear();
  ids_.clear();
  depth_ = 0;
  if (n == 0) return;
  std::vector<BuildItem> items(n);
  for (std::size_t i = 0; i < n; ++i) {
    Aabb b;
    for (const std::uint32_t v : triangles[i]) b.Extend(positions[v]);
    items[i] = {b, 0.5f * (b.min + b.max), static_cast<std::uint32_t>(i)};
  }
  nodes_.reserve(2 * n / kLeafMax + 2);
  // Iterative build: each entry is a node to fill with items [begin, end).
  struct Task {
    std::uint32_t node, begin, end;
    int depth;
  };
  std::vector<Task> stack;
  nodes_.push_back({});
  stack.push_back({0, 0, static_cast<std::uint32_t>(n), 1});
  while (!stack.empty()) {
    const Task task = stack.back();
    stack.pop_back();
    depth_ = std::max(depth_, task.depth);
    Aabb box, cbox;
    for (std::uint32_t i = task.begin; i < task.end; ++i) {
      box.Extend(items[i].box);
      cbox.Extend(items[i].centroid);
    }
    Node& node = nodes_[task.node];
    for (int k = 0; k < 3; ++k) {
      node.lo[k] = box.min[k];
      node.hi[k] = box.max[k];
    }
    const std::uint32_t count = task.end - task.begin;
    const auto make_leaf = [&] {
      nodes_[task.node].first = task.begin;
      nodes_[task.node].count = static_cast<std::uint16_t>(count);
      nodes_[task.node].axis = 0;
    };
    if (count <= kLeafMax) {
      make_leaf();
      continue;
    }
    // Binned SAH (Wald 2007) on the centroid bounds' longest axis.
    const Vector3f extent = cbox.max - cbox.min;
    int axis = 0;
    if (extent.y() > extent[axis]) axis = 1;
    if (extent.z() > extent[axis]) axis = 2;
    std::uint32_t mid = task.begin + count / 2;
    bool median = false;
    if (extent[axis] <= 0.0f) {
      // Coincident centroids: any split is as good; a leaf while its count fits.
      if (count <= 255) {
        make_leaf();
        continue;
      }
    } else if (task.depth >= kMaxSahDepth) {
      median = true;
    } else {
      std::array<Aabb, kBins> bins;
      std::array<std::uint32_t, kBins> counts{};
      const float scale = static_cast<float>(kBins) / extent[axis];
      const auto bin_of = [&](const BuildItem& it) {
        return std::min(kBins - 1, static_cast<int>((it.centroid[axis] - cbox.min[axis]) * scale));
      };
      for (std::uint32_t i = task.begin; i < task.end; ++i) {
        const int b = bin_of(items[i]);
        bins[static_cast<std::size_t>(b)].Extend(items[i].box);
        ++counts[static_cast<std::size_t>(b)];
      }
      std::array<float, kBins> right_cost{};
      Aabb acc;
      std::uint32_t acc_n = 0;
      for (int b = kBins - 1; b > 0; --b) {
        acc.Extend(bins[static_cast<std::size_t>(b)]);
        acc_n += counts[static_cast<std::size_t>(b)];
        right_cost[static_cast<std::size_t>(b)] = HalfArea(acc) * static_cast<float>(acc_n);
      }
      Aabb left;
      std::uint32_t left_n = 0;
      float best = kInf;
      int best_split = -1;
      for (int b = 1; b < kBins; ++b) {
        left.Extend(bins[static_cast<std::size_t>(b - 1)]);
        left_n += counts[static_cast<std::size_t>(b - 1)];
        if (left_n == 0 || left_n == count) continue;
        const float cost =
            HalfArea(left) * static_cast<float>(left_n) + right_cost[static_cast<std::size_t>(b)];
        if (cost < best) {
          best = cost;
          best_split = b;
        }
      }
      const float leaf_cost = HalfArea(box) * static_cast<float>(count);
      if (count <= 16 && best >= leaf_cost) {
        make_leaf();
        continue;
      }
      if (best_split > 0) {
        const auto it = std::partition(items.begin() + task.begin, items.begin() + task.end,
                                       [&](const BuildItem& x) { return bin_of(x) < best_split; });
        mid = static_cast<std::uint32_t>(it - items.begin());
      }
    }
    if (median || mid == task.begin || mid == task.end) {
      if (mid == task.begin || mid == task.end) mid = task.begin + count / 2;
      std::nth_element(items.begin() + task.begin, items.begin() + mid, items.begin() + task.end,
                       [axis](const BuildItem& a, const BuildItem& b) {
                         return a.centroid[axis] < b.centroid[axis];
                       });
    }
    const auto left_index = static_cast<std::uint32_t>(nodes_.size());
    nodes_.push_back({});
    const auto right_index = static_cast<std::uint32_t>(nodes_.size());
    nodes_.push_back({});
    // `node` may dangle after push_back: write through the index.
    nodes_[task.node].first = right_index;
    nodes_[task.node].count = 0;
    nodes_[task.node].axis = static_cast<std::uint16_t>(axis);
    stack.push_back({right_index, mid, task.end, task.depth + 1});
    stack.push_back({left_index, task.begin, mid, task.depth + 1});
  }
  // Left children must directly follow their parent for the traversals: rebuild the layout depth
  // first.
  std::vector<Node> ordered;
  ordered.reserve(nodes_.size());
  struct Move {
    std::uint32_t src, parent_slot;
    bool is_right;
  };
  std::vector<Move> todo = {{0, 0, false}};
  while (!todo.empty()) {
    const Move m = todo.back();
    todo.pop_back();
    const auto slot = static_cast<std::uint32_t>(ordered.size());
    ordered.push_back(nodes_[m.src]);
    if (m.is_right) ordered[m.parent_slot].first = slot;
    const Node& src = nodes_[m.src];
    if (src.count == 0) {
      todo.push_back({src.first, slot, true});       // right, placed after the whole left subtree
      todo.push_back({src.first - 1, slot, false});  // left (allocated just before the right), next
    }
  }
  nodes_ = std::move(ordered);
  tris_.resize(n);
  ids_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Triangle& t = triangles[items[i].id];
    tris_[i] = {positions[t[0]], positions[t[1]], positions[t[2]]};
    ids_[i] = items[i].id;
  }
}

RayHit TriangleBvh::Intersect(const Vector3f& origin, const Vector3f& dir, float t_min,
                              float t_max) const {
  RayHit best;
  if (nodes_.empty()) return best;
  best.t = t_max;
  const float inv[3] = {1.0f / dir.x(), 1.0f / dir.y(), 1.0f / dir.z()};
  const float o[3] = {origin.x(), origin.y(), origin.z()};
  const bool neg[3] = {dir.x() < 0, dir.y() < 0, dir.z() < 0};
  // Slab test (Kay & Kajiya 1986); returns the entry distance or +inf.
  const auto enter = [&](const Node& nd) {
    float t0 = t_min, t1 = best.t;
    for (int k = 0; k < 3; ++k) {
      float a = (nd.lo[k] - o[k]) * inv[k], b = (nd.hi[k] - o[k]) * inv[k];
      if (a > b) std::swap(a, b);
      t0 = a > t0 ? a : t0;
      t1 = b < t1 ? b : t1;
    }
    return t0 <= t1 ? t0 : kInf;
  };
  std::uint32_t stack[kStackSize];
  int sp = 0;
  std::uint32_t node = 0;
  if (enter(nodes_[0]) == kInf) return RayHit{};
  for (;;) {
    const Node& nd = nodes_[node];
    if (nd.count > 0) {
      for (std::uint32_t i = nd.first; i < nd.first + nd.count; ++i) {
        // Möller & Trumbore 1997.
        const Tri& tr = tris_[i];
        const Vector3f e1 = tr.b - tr.a, e2 = tr.c - tr.a;
        const Vector3f p = dir.cross(e2);
        const float det = e1.dot(p);
        if (std::abs(det) < 1e-12f) continue;
        const float inv_det = 1.0f / det;
        const Vector3f s = origin - tr.a;
        const float b1 = s.dot(p) * inv_det;
        if (b1 < -kEdgeTol || b1 > 1.0f + kEdgeTol) continue;
        const Vector3f q = s.cross(e1);
        const float b2 = dir.dot(q) * inv_det;
        if (b2 < -kEdgeTol || b1 + b2 > 1.0f + kEdgeTol) continue;
        const float t = e2.dot(q) * inv_det;
        if (t > t_min && t < best.t) {
          best.t = t;
          best.triangle = ids_[i];
          best.b1 = b1;
          best.b2 = b2;
        }
      }
    } else {
      std::uint32_t near = node + 1, far = nd.first;
      if (neg[nd.axis]) std::swap(near, far);
      const float tn = enter(nodes_[near]), tf = enter(nodes_[far]);
      const bool hn = tn != kInf, hf = tf != kInf;
      if (hn && hf) {
        if (tf < tn) std::swap(near, far);
        if (sp < kStackSize) stack[sp++] = far;
        node = near;
        continue;
      }
      if (hn) {
        node = near;
        continue;
      }
      if (hf) {
        node = far;
        continue;
      }
    }
    // Pop, skipping nodes now farther than the best hit.
    bool found = false;
    while (sp > 0) {
      const std::uint32_t cand = stack[--sp];
      if (enter(nodes_[cand]) != kInf) {
        node = cand;
        found = true;
        break;
      }
    }
    if (!found) break;
  }
  if (!best.hit()) best.t = kInf;
  return best;
}

ClosestPoint TriangleBvh::Closest(const Vector3f& p) const { return ClosestWithin(p, kInf); }

ClosestPoint TriangleBvh::ClosestWithin(const Vector3f& p, float max_distance) const {
  ClosestPoint best;
  float best_d2 = max_distance == kInf ? kInf : max_distance * max_distance;
  best.distance = max_distance;
  if (nodes_.empty()) return best;
  std::uint32_t stack[kStackSize];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const std::uint32_t index = stack[--top];
    const Node& node = nodes_[index];
    if (BoxDistanceSquared(p, node) >= best_d2) continue;
    if (node.count > 0) {
      for (std::uint32_t i = node.first; i < node.first + node.count; ++i) {
        const Tri& t = tris_[i];
        const Vector3f q = ClosestPointOnTriangle(p, t.a, t.b, t.c);
        const float d2 = (q - p).squaredNorm();
        if (d2 < best_d2) {
          best_d2 = d2;
          best.point = q;
          best.triangle = ids_[i];
        }
      }
      continue;
    }
    // Visit the nearer child first so the bound tightens sooner.
    const std::uint32_t l = index + 1, r = node.first;
    const float dl = BoxDistanceSquared(p, nodes_[l]);
    const float dr = BoxDistanceSquared(p, nodes_[r]);
    if (dl < dr) {
      if (dr < best_d2) stack[top++] = r;
      if (dl < best_d2) stack[top++] = l;
    } else {
      if (dl < best_d2) stack[top++] = l;
      if (dr < best_d2) stack[top++] = r;
    }
  }
  if (best_d2 < kInf && (max_distance == kInf || best_d2 < max_distance * max_distance)) {
    best.distance = std::sqrt(best_d2);
  }
  return best;
}

}  // namespace telemesh
