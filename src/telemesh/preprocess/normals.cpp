#include "telemesh/preprocess/normals.hpp"

#include <algorithm>
#include <queue>

#include <fmt/format.h>
#include <Eigen/Eigenvalues>
#include <nanoflann.hpp>

namespace telemesh::preprocess {
namespace {

// nanoflann's dataset interface over the caller's points (not copied).
struct SpanAdaptor {
  const Eigen::Vector3f* points = nullptr;
  std::size_t count = 0;
  std::size_t kdtree_get_point_count() const { return count; }
  float kdtree_get_pt(std::size_t i, std::size_t d) const {
    return points[i][static_cast<Eigen::Index>(d)];
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, SpanAdaptor>,
                                                 SpanAdaptor, 3, std::uint32_t>;

constexpr int kMaxK = 64;

}  // namespace

struct TangentPlaneScratch::Impl {
  SpanAdaptor adaptor;
  std::unique_ptr<Tree> tree;
  int k = 0;
  std::vector<std::uint32_t> neighbours;  // n * k, the point itself first
  // The neighbour graph made symmetric (CSR), for the tree walk.
  std::vector<std::uint32_t> adj_start, adj;
  std::vector<std::uint8_t> done;
  struct Item {
    float cost;
    std::uint32_t node, parent;
    bool operator<(const Item& o) const { return cost > o.cost; }  // min-heap
  };
  std::vector<Item> heap;
  std::vector<std::uint32_t> order;  // points by height, for the roots
};

TangentPlaneScratch::TangentPlaneScratch() : impl(std::make_unique<Impl>()) {}
TangentPlaneScratch::~TangentPlaneScratch() = default;
TangentPlaneScratch::TangentPlaneScratch(TangentPlaneScratch&&) noexcept = default;
TangentPlaneScratch& TangentPlaneScratch::operator=(TangentPlaneScratch&&) noexcept = default;

Status EstimateTangentPlanes(std::span<const Eigen::Vector3f> points,
                             const TangentPlaneConfig& config, const Parallel& pool,
                             TangentPlaneScratch& scratch, std::vector<Eigen::Vector3f>& centres,
                             std::vector<Eigen::Vector3f>& normals) {
  if (config.k < 3 || config.k > kMaxK) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("tangent planes: k = {} is outside 3..{}", config.k, kMaxK));
  }
  TangentPlaneScratch::Impl& s = *scratch.impl;
  const std::size_t n = points.size();
  centres.resize(n);
  normals.resize(n);
  s.k = static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(config.k), n));
  s.neighbours.resize(n * static_cast<std::size_t>(s.k));
  s.tree.reset();
  if (n == 0) return {};
  s.adaptor = {points.data(), n};
  s.tree = std::make_unique<Tree>(3, s.adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  const std::size_t k = static_cast<std::size_t>(s.k);
  pool.For(0, static_cast<std::int64_t>(n), 1024, [&](std::int64_t b, std::int64_t e) {
    std::uint32_t idx[kMaxK];
    float d2[kMaxK];
    for (std::int64_t i = b; i < e; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      const std::size_t got = s.tree->knnSearch(points[ui].data(), k, idx, d2);
      Eigen::Vector3f mean = Eigen::Vector3f::Zero();
      for (std::size_t j = 0; j < got; ++j) mean += points[idx[j]];
      mean /= static_cast<float>(std::max<std::size_t>(got, 1));
      Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();
      for (std::size_t j = 0; j < got; ++j) {
        const Eigen::Vector3f d = points[idx[j]] - mean;
        cov.noalias() += d * d.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> eig;
      eig.computeDirect(cov);
      centres[ui] = mean;
      normals[ui] = eig.eigenvectors().col(0).normalized();
      std::uint32_t* out = &s.neighbours[ui * k];
      for (std::size_t j = 0; j < k; ++j)
        out[j] = j < got ? idx[j] : static_cast<std::uint32_t>(ui);
    }
  });
  return {};
}

std::size_t OrientNormalsByTree(std::span<const Eigen::Vector3f> points,
                                std::span<Eigen::Vector3f> normals, const Eigen::Vector3f& up,
                                TangentPlaneScratch& scratch) {
  TangentPlaneScratch::Impl& s = *scratch.impl;
  const std::size_t n = points.size();
  const auto k = static_cast<std::size_t>(s.k);
  if (n == 0 || normals.size() != n || s.neighbours.size() != n * k) return 0;
  // Symmetric neighbour graph: i - j when either lists the other.
  s.adj_start.assign(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 1; j < k; ++j) {
      const std::uint32_t m = s.neighbours[i * k + j];
      if (m == i) continue;
      ++s.adj_start[i + 1];
      ++s.adj_start[m + 1];
    }
  }
  for (std::size_t i = 0; i < n; ++i) s.adj_start[i + 1] += s.adj_start[i];
  s.adj.resize(s.adj_start[n]);
  {
    std::vector<std::uint32_t>& fill = s.order;  // reused as per-node write cursors
    fill.assign(s.adj_start.begin(), s.adj_start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t j = 1; j < k; ++j) {
        const std::uint32_t m = s.neighbours[i * k + j];
        if (m == i) continue;
        s.adj[fill[i]++] = m;
        s.adj[fill[m]++] = static_cast<std::uint32_t>(i);
      }
    }
  }
  // Roots in order of height: each part of the graph is entered at its highest point.
  s.order.resize(n);
  for (std::size_t i = 0; i < n; ++i) s.order[i] = static_cast<std::uint32_t>(i);
  std::sort(s.order.begin(), s.order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return points[a].dot(up) > points[b].dot(up);
  });
  s.done.assign(n, 0);
  std::size_t flipped = 0;
  for (const std::uint32_t root : s.order) {
    if (s.done[root]) continue;
    if (normals[root].dot(up) < 0) {
      normals[root] = -normals[root];
      ++flipped;
    }
    // Prim's algorithm: grow the minimum spanning tree of 1 - |n_i . n_j| from the root, turning
    // each node's normal to agree with the tree neighbour it is reached from.
    s.heap.clear();
    s.heap.push_back({0.0f, root, root});
    while (!s.heap.empty()) {
      std::pop_heap(s.heap.begin(), s.heap.end());
      const TangentPlaneScratch::Impl::Item it = s.heap.back();
      s.heap.pop_back();
      if (s.done[it.node]) continue;
      s.done[it.node] = 1;
      if (it.node != it.parent && normals[it.node].dot(normals[it.parent]) < 0) {
        normals[it.node] = -normals[it.node];
        ++flipped;
      }
      const Eigen::Vector3f& ni = normals[it.node];
      for (std::uint32_t a = s.adj_start[it.node]; a < s.adj_start[it.node + 1]; ++a) {
        const std::uint32_t m = s.adj[a];
        if (s.done[m]) continue;
        s.heap.push_back({1.0f - std::abs(ni.dot(normals[m])), m, it.node});
        std::push_heap(s.heap.begin(), s.heap.end());
      }
    }
  }
  return flipped;
}

void OrientNormalsTowards(std::span<const Eigen::Vector3f> points,
                          std::span<Eigen::Vector3f> normals, const Eigen::Vector3f& viewpoint,
                          std::size_t begin, std::size_t end) {
  end = std::min({end, points.size(), normals.size()});
  for (std::size_t i = begin; i < end; ++i) {
    if (normals[i].dot(viewpoint - points[i]) < 0) normals[i] = -normals[i];
  }
}

}  // namespace telemesh::preprocess
