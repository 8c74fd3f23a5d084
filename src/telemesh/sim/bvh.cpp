#include "telemesh/sim/bvh.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace telemesh::sim {
namespace {

using Eigen::Vector3f;

constexpr int kBins = 12;
constexpr int kLeafMax = 4;
// Barycentric slack: a ray through a shared edge or vertex must not slip between the two triangles
// (float rounding can put it just outside both); the nearer of any overlapping hits wins.
constexpr float kEdgeTol = 1e-6f;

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

}  // namespace

void Bvh::Build(const std::vector<Vector3f>& positions, const std::vector<Triangle>& triangles) {
  const std::size_t n = triangles.size();
  std::vector<BuildItem> items(n);
  for (std::size_t i = 0; i < n; ++i) {
    Aabb b;
    for (const std::uint32_t v : triangles[i]) b.Extend(positions[v]);
    items[i] = {b, 0.5f * (b.min + b.max), static_cast<std::uint32_t>(i)};
  }
  nodes_.clear();
  nodes_.reserve(2 * n / kLeafMax + 2);
  depth_ = 0;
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
    if (extent[axis] <= 0.0f) {
      if (count <= 255) {
        make_leaf();
        continue;
      }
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
      float best = std::numeric_limits<float>::infinity();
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
    if (mid == task.begin || mid == task.end) {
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
    (void)left_index;
    stack.push_back({right_index, mid, task.end, task.depth + 1});
    stack.push_back({left_index, task.begin, mid, task.depth + 1});
  }
  // Left children must directly follow their parent for the traversal: rebuild the layout depth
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
      todo.push_back({src.first, slot, true});  // right, placed after the whole left subtree
      todo.push_back(
          {src.first - 1, slot, false});  // left (allocated just before the right), placed next
    }
  }
  nodes_ = std::move(ordered);
  tris_.resize(n);
  ids_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Triangle& t = triangles[items[i].id];
    const Vector3f& a = positions[t[0]];
    tris_[i] = {a, positions[t[1]] - a, positions[t[2]] - a};
    ids_[i] = items[i].id;
  }
}

RayHit Bvh::Intersect(const Vector3f& origin, const Vector3f& dir, float t_min, float t_max) const {
  RayHit best;
  if (nodes_.empty() || tris_.empty()) return best;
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
    return t0 <= t1 ? t0 : std::numeric_limits<float>::infinity();
  };
  std::uint32_t stack[64];
  int sp = 0;
  std::uint32_t node = 0;
  if (enter(nodes_[0]) == std::numeric_limits<float>::infinity()) return RayHit{};
  for (;;) {
    const Node& nd = nodes_[node];
    if (nd.count > 0) {
      for (std::uint32_t i = nd.first; i < nd.first + nd.count; ++i) {
        // Möller & Trumbore 1997.
        const Tri& tr = tris_[i];
        const Vector3f p = dir.cross(tr.e2);
        const float det = tr.e1.dot(p);
        if (std::abs(det) < 1e-12f) continue;
        const float inv_det = 1.0f / det;
        const Vector3f s = origin - tr.v0;
        const float b1 = s.dot(p) * inv_det;
        if (b1 < -kEdgeTol || b1 > 1.0f + kEdgeTol) continue;
        const Vector3f q = s.cross(tr.e1);
        const float b2 = dir.dot(q) * inv_det;
        if (b2 < -kEdgeTol || b1 + b2 > 1.0f + kEdgeTol) continue;
        const float t = tr.e2.dot(q) * inv_det;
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
      const bool hn = tn != std::numeric_limits<float>::infinity(),
                 hf = tf != std::numeric_limits<float>::infinity();
      if (hn && hf) {
        if (tf < tn) std::swap(near, far);
        if (sp < 64) stack[sp++] = far;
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
      if (enter(nodes_[cand]) != std::numeric_limits<float>::infinity()) {
        node = cand;
        found = true;
        break;
      }
    }
    if (!found) break;
  }
  if (!best.hit()) best.t = std::numeric_limits<float>::infinity();
  return best;
}

}  // namespace telemesh::sim
