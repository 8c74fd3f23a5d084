// Terrain nodes (docs/fleet.md, "Terrain nodes"). Seed 003 section 3.2: ground points update a
// mesh per node, textured from the cameras; non-ground points are coloured and split by node.
//
// Per node: a height field of cells x cells (count, mean and variance of the ground heights, an
// exponentially weighted running estimate once a cell has 1000 points, so it keeps adapting);
// a texture of texture_px^2 texels with a quality byte each (0: never seen; else higher for a
// nearer camera); coloured points one per voxel. The scan's cost is bounded by what it touches:
// each touched cell is textured once per scan by its best camera through an affine map of the
// cell's texels into the image (three projections per cell instead of one per texel).
#include "telemesh/fleet/terrain.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>
#include <zstd.h>

#include "telemesh/core/little_endian.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::fleet {
namespace {

constexpr std::uint32_t kStateMagic = 0x5354'4D54;  // "TMTS"
constexpr std::uint8_t kStateVersion = 1;
constexpr std::size_t kStateHeaderSize = 68;
constexpr Rgb8 kGrey{128, 128, 128};
constexpr int kDepthBlock = 8;          // pixels per side of a cell of a camera's occluder buffer
constexpr float kOcclusionRel = 0.05f;  // a surface is hidden behind an occluder this much nearer
constexpr float kOcclusionAbs = 0.3f;   // ... plus this (metres)
constexpr std::uint32_t kMeanWindow = 1000;  // cell estimates become exponentially weighted

// A camera ready for projection: world to camera in float, intrinsics, distortion, and the
// nearest non-ground depth per block of pixels (the occluders this scan saw).
struct Cam {
  Eigen::Matrix3f R;
  Eigen::Vector3f t, centre;
  float fx, fy, cx, cy;
  float k[8];
  bool distorted;
  int w, h, bw, bh;
  ImageView<const Rgb8> image;
  std::vector<float> depth;
};

// Pixel of p_cam (z > 0): pinhole and OpenCV's rational Brown-Conrady distortion.
inline void Project(const Cam& c, const Eigen::Vector3f& p, float& u, float& v) {
  float x = p.x() / p.z(), y = p.y() / p.z();
  if (c.distorted) {
    const float r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    const float radial = (1 + c.k[0] * r2 + c.k[1] * r4 + c.k[4] * r6) /
                         (1 + c.k[5] * r2 + c.k[6] * r4 + c.k[7] * r6);
    const float xd = x * radial + 2 * c.k[2] * x * y + c.k[3] * (r2 + 2 * x * x);
    const float yd = y * radial + c.k[2] * (r2 + 2 * y * y) + 2 * c.k[3] * x * y;
    x = xd;
    y = yd;
  }
  u = c.fx * x + c.cx;
  v = c.fy * y + c.cy;
}

inline bool Inside(const Cam& c, float u, float v) {
  return u >= -0.5f && v >= -0.5f && u < static_cast<float>(c.w) - 0.5f &&
         v < static_cast<float>(c.h) - 0.5f;
}

inline float& DepthAt(Cam& c, float u, float v) {
  const int bx = std::clamp(static_cast<int>(u + 0.5f) / kDepthBlock, 0, c.bw - 1);
  const int by = std::clamp(static_cast<int>(v + 0.5f) / kDepthBlock, 0, c.bh - 1);
  return c.depth[static_cast<std::size_t>(by * c.bw + bx)];
}

inline bool Occluded(const Cam& c, float u, float v, float z) {
  const int bx = std::clamp(static_cast<int>(u + 0.5f) / kDepthBlock, 0, c.bw - 1);
  const int by = std::clamp(static_cast<int>(v + 0.5f) / kDepthBlock, 0, c.bh - 1);
  return c.depth[static_cast<std::size_t>(by * c.bw + bx)] <
         z * (1 - kOcclusionRel) - kOcclusionAbs;
}

inline Rgb8 Sample(const Cam& c, float u, float v) {
  // Inside() holds: u, v >= -0.5, so truncation rounds to nearest.
  const int x = std::min(static_cast<int>(u + 0.5f), c.w - 1);
  const int y = std::min(static_cast<int>(v + 0.5f), c.h - 1);
  return c.image(x, y);
}

std::uint8_t Quality(float dist, float max_range) {
  const float q = 255.0f - std::round(dist * 254.0f / max_range);
  return static_cast<std::uint8_t>(std::clamp(q, 1.0f, 255.0f));
}

std::uint64_t VoxelKey(float lx, float ly, float lz, float inv_voxel) {
  const auto vx =
      static_cast<std::uint64_t>(std::clamp(std::floor(lx * inv_voxel), 0.0f, 2097151.0f));
  const auto vy =
      static_cast<std::uint64_t>(std::clamp(std::floor(ly * inv_voxel), 0.0f, 2097151.0f));
  const auto vz = static_cast<std::uint64_t>(
      std::clamp(std::floor(lz * inv_voxel) + 1048576.0f, 0.0f, 2097151.0f));
  return vx | vy << 21 | vz << 42;
}

// Voxel key -> point index, open addressing with linear probing: the non-ground points' lookup is
// the scan's hottest loop, and std::unordered_map's bucket chains miss the cache on every point.
class VoxelTable {
 public:
  const std::uint32_t* Find(std::uint64_t key) const {
    if (keys_.empty()) return nullptr;
    for (std::size_t i = Slot(key);; i = (i + 1) & mask_) {
      if (keys_[i] == key) return &values_[i];
      if (keys_[i] == kEmpty) return nullptr;
    }
  }
  // Precondition: the key is not in the table.
  void Insert(std::uint64_t key, std::uint32_t value) {
    if (2 * (size_ + 1) > keys_.size()) Grow();
    std::size_t i = Slot(key);
    while (keys_[i] != kEmpty) i = (i + 1) & mask_;
    keys_[i] = key;
    values_[i] = value;
    ++size_;
  }

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};  // VoxelKey uses 63 bits
  std::size_t Slot(std::uint64_t key) const {
    const std::uint64_t h = key * 0x9E37'79B9'7F4A'7C15ull;
    return static_cast<std::size_t>(h >> 32) & mask_;
  }
  void Grow() {
    std::vector<std::uint64_t> keys = std::move(keys_);
    std::vector<std::uint32_t> values = std::move(values_);
    const std::size_t cap = std::max<std::size_t>(1024, 2 * keys.size());
    keys_.assign(cap, kEmpty);
    values_.assign(cap, 0);
    mask_ = cap - 1;
    size_ = 0;
    for (std::size_t i = 0; i < keys.size(); ++i) {
      if (keys[i] != kEmpty) Insert(keys[i], values[i]);
    }
  }
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> values_;
  std::size_t mask_ = 0;
  std::uint32_t size_ = 0;
};

Unexpected StateError(NodeKey key, std::string what) {
  return MakeError(ErrorCode::kCorrupt,
                   fmt::format("terrain node state {}: {}", NodeName(key), what));
}

}  // namespace

struct TerrainBuilder::Node {
  NodeKey key;
  double origin_z = 0;
  std::vector<std::uint32_t> count;   // per cell, row-major from the south-west corner
  std::vector<float> mean, var;       // heights relative to origin_z
  std::vector<Rgb8> texel;            // row 0 is the north edge
  std::vector<std::uint8_t> quality;  // per texel, 0: never seen
  std::vector<std::uint8_t> cell_q;   // per cell: the lowest texel quality inside it (derived)
  std::vector<float> xyz;             // node-local
  std::vector<std::uint8_t> rgb;
  std::vector<std::uint8_t> coloured;  // per point: 1 from a camera, 0 grey
  VoxelTable voxels;
  std::vector<std::uint32_t> stamp;    // per cell: the last scan that touched it
  std::vector<std::uint32_t> touched;  // cells this scan touched
  std::uint32_t node_stamp = 0;        // the last scan that changed the node
};

struct TerrainBuilder::Scratch {
  std::uint32_t scan = 0;
  std::vector<Cam> cams;
  std::vector<Node*> changed;
  std::vector<Node*> grid;           // AddScan: nodes around the scan
  std::vector<std::int32_t> corner;  // BuildView: vertex of each cell corner, -1 none
  std::vector<float> corner_z;
  std::vector<std::uint8_t> corner_n;
  std::vector<int> texel_cell;  // texel column/row -> cell column/row (same on both axes)
  std::vector<int> cell_texel;  // cell column/row -> first texel (cells + 1 entries)
  ColorImage image;
  std::vector<std::uint8_t> raw;
  // SaveState's compressor: zstd level 1 with its content checksum, so a damaged state is refused.
  struct CctxFree {
    void operator()(ZSTD_CCtx* c) const { ZSTD_freeCCtx(c); }
  };
  std::unique_ptr<ZSTD_CCtx, CctxFree> cctx;
};

TerrainBuilder::TerrainBuilder(const TerrainConfig& config)
    : config_(config), scratch_(std::make_unique<Scratch>()) {
  cells_ = std::max(1, static_cast<int>(std::lround(config_.node_size_m / config_.cell_m)));
  cell_m_ = config_.node_size_m / cells_;
  const int T = config_.texture_px;
  // Texel u belongs to the cell holding its centre; cells' texels are contiguous ranges.
  scratch_->texel_cell.resize(static_cast<std::size_t>(T));
  scratch_->cell_texel.assign(static_cast<std::size_t>(cells_) + 1, T);
  for (int u = T - 1; u >= 0; --u) {
    const int c = std::min(cells_ - 1, static_cast<int>((u + 0.5) * cells_ / T));
    scratch_->texel_cell[static_cast<std::size_t>(u)] = c;
    scratch_->cell_texel[static_cast<std::size_t>(c)] = u;
  }
  for (int c = cells_ - 1; c >= 0; --c) {  // a cell narrower than a texel gets an empty range
    auto& f = scratch_->cell_texel;
    f[static_cast<std::size_t>(c)] =
        std::min(f[static_cast<std::size_t>(c)], f[static_cast<std::size_t>(c) + 1]);
  }
}
TerrainBuilder::~TerrainBuilder() = default;
TerrainBuilder::TerrainBuilder(TerrainBuilder&&) noexcept = default;
TerrainBuilder& TerrainBuilder::operator=(TerrainBuilder&&) noexcept = default;

TerrainBuilder::Node& TerrainBuilder::NodeFor(NodeKey key, double z_hint) {
  auto& slot = nodes_[key];
  if (!slot) {
    slot = std::make_unique<Node>();
    Node& n = *slot;
    n.key = key;
    n.origin_z = std::floor(z_hint);
    const auto nc = static_cast<std::size_t>(cells_) * static_cast<std::size_t>(cells_);
    n.count.assign(nc, 0);
    n.mean.assign(nc, 0);
    n.var.assign(nc, 0);
    n.cell_q.assign(nc, 0);
    n.stamp.assign(nc, 0);
    // The texture is allocated when a camera first sees the node.
  }
  return *slot;
}

Status TerrainBuilder::AddScan(const TerrainScan& scan, std::vector<NodeKey>& dirty) {
  dirty.clear();
  if (scan.ground.size() != scan.points_world.size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("terrain scan: {} ground flags for {} points", scan.ground.size(),
                                 scan.points_world.size()));
  }
  Scratch& s = *scratch_;
  const std::uint32_t stamp = ++s.scan;
  s.changed.clear();
  // Cameras, and the nearest non-ground surface per block of each.
  s.cams.resize(scan.cameras.size());
  for (std::size_t k = 0; k < scan.cameras.size(); ++k) {
    const TerrainCamera& in = scan.cameras[k];
    if (in.model == nullptr || in.image.empty() || in.image.width() != in.model->intrinsics.width ||
        in.image.height() != in.model->intrinsics.height) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("terrain scan: camera {} lacks its model or an image of the "
                                   "model's size",
                                   k));
    }
    Cam& c = s.cams[k];
    const Transform3d T_cam_world = in.T_world_cam.Inverse();
    c.R = T_cam_world.R.cast<float>();
    c.t = T_cam_world.t.cast<float>();
    c.centre = in.T_world_cam.t.cast<float>();
    const PinholeIntrinsics& ki = in.model->intrinsics;
    c.fx = static_cast<float>(ki.fx);
    c.fy = static_cast<float>(ki.fy);
    c.cx = static_cast<float>(ki.cx);
    c.cy = static_cast<float>(ki.cy);
    const Distortion& d = in.model->distortion;
    const double kd[8] = {d.k1, d.k2, d.p1, d.p2, d.k3, d.k4, d.k5, d.k6};
    for (int i = 0; i < 8; ++i) c.k[i] = static_cast<float>(kd[i]);
    c.distorted = !d.IsZero();
    c.w = ki.width;
    c.h = ki.height;
    c.bw = (c.w + kDepthBlock - 1) / kDepthBlock;
    c.bh = (c.h + kDepthBlock - 1) / kDepthBlock;
    c.image = in.image;
    c.depth.assign(static_cast<std::size_t>(c.bw * c.bh), std::numeric_limits<float>::infinity());
  }
  const std::size_t np = scan.points_world.size();
  for (std::size_t i = 0; i < np; ++i) {
    if (scan.ground[i] != 0) continue;
    for (Cam& c : s.cams) {
      const Eigen::Vector3f p = c.R * scan.points_world[i] + c.t;
      if (p.z() < 0.3f) continue;
      float u, v;
      Project(c, p, u, v);
      if (!Inside(c, u, v)) continue;
      float& d = DepthAt(c, u, v);
      d = std::min(d, p.z());
    }
  }

  const double size = config_.node_size_m;
  const auto inv_cell = static_cast<float>(1.0 / cell_m_);
  const auto inv_voxel = static_cast<float>(1.0 / config_.point_voxel_m);
  const auto fsize = static_cast<float>(size);
  const std::uint32_t min_points = static_cast<std::uint32_t>(std::max(1, config_.min_cell_points));
  Node* node = nullptr;
  NodeKey last{std::numeric_limits<std::int32_t>::min(), 0};
  float ox = 0, oy = 0;
  // Nodes near the scan's first point through a grid of pointers (filled on first use), others
  // through the map: consecutive points of a revolution hop between nodes all the time.
  constexpr int kGridHalf = 16, kGridSide = 2 * kGridHalf + 1;
  s.grid.assign(kGridSide * kGridSide, nullptr);
  NodeKey grid_centre{0, 0};
  for (const Eigen::Vector3f& p : scan.points_world) {
    if (p.allFinite()) {
      grid_centre = NodeKeyAt(p.x(), p.y(), size);
      break;
    }
  }
  auto node_at = [&](const Eigen::Vector3f& p) -> Node& {
    const NodeKey key = NodeKeyAt(p.x(), p.y(), size);
    if (node == nullptr || key != last) {
      const int gx = key.ix - grid_centre.ix + kGridHalf;
      const int gy = key.iy - grid_centre.iy + kGridHalf;
      if (gx >= 0 && gy >= 0 && gx < kGridSide && gy < kGridSide) {
        Node*& slot = s.grid[static_cast<std::size_t>(gy * kGridSide + gx)];
        if (slot == nullptr) slot = &NodeFor(key, p.z());
        node = slot;
      } else {
        node = &NodeFor(key, p.z());
      }
      last = key;
      const Eigen::Vector2d o = NodeOrigin(key, size);
      ox = static_cast<float>(o.x());
      oy = static_cast<float>(o.y());
    }
    return *node;
  };
  auto mark = [&](Node& n) {
    if (n.node_stamp != stamp) {
      n.node_stamp = stamp;
      n.touched.clear();
      s.changed.push_back(&n);
    }
  };
  const float outlier = config_.outlier_m;
  for (std::size_t i = 0; i < np; ++i) {
    const Eigen::Vector3f& p = scan.points_world[i];
    if (!p.allFinite()) continue;
    Node& n = node_at(p);
    const float lx = std::clamp(p.x() - ox, 0.0f, fsize), ly = std::clamp(p.y() - oy, 0.0f, fsize);
    const float lz = static_cast<float>(p.z() - n.origin_z);
    if (scan.ground[i] != 0) {
      // Ground: the cell's robust running height.
      const int cx = std::min(cells_ - 1, static_cast<int>(lx * inv_cell));
      const int cy = std::min(cells_ - 1, static_cast<int>(ly * inv_cell));
      const auto c = static_cast<std::size_t>(cy * cells_ + cx);
      std::uint32_t& cnt = n.count[c];
      const float delta = lz - n.mean[c];
      if (cnt >= 3 && std::fabs(delta) > std::max(outlier, 3.0f * std::sqrt(n.var[c]))) continue;
      cnt = std::min(cnt + 1, 0xFFFF'FFFFu - 1);
      const float w = 1.0f / static_cast<float>(std::min(cnt, kMeanWindow));
      n.mean[c] += delta * w;
      n.var[c] = (1 - w) * (n.var[c] + w * delta * delta);  // West 1979, weighted variance
      mark(n);
      if (n.stamp[c] != stamp) {
        n.stamp[c] = stamp;
        n.touched.push_back(static_cast<std::uint32_t>(c));
      }
      continue;
    }
    // Non-ground: colour from the nearest camera that sees the point unoccluded, then one point
    // per voxel, capped.
    Rgb8 colour = kGrey;
    bool seen = false;
    float best = std::numeric_limits<float>::infinity();
    for (const Cam& cam : s.cams) {
      const Eigen::Vector3f q = cam.R * p + cam.t;
      if (q.z() < 0.3f || q.z() >= best) continue;
      float u, v;
      Project(cam, q, u, v);
      if (!Inside(cam, u, v) || Occluded(cam, u, v, q.z())) continue;
      best = q.z();
      colour = Sample(cam, u, v);
      seen = true;
    }
    const std::uint64_t key = VoxelKey(lx, ly, lz, inv_voxel);
    if (const std::uint32_t* found = n.voxels.Find(key)) {
      const std::uint32_t k = *found;
      if (seen && n.coloured[k] == 0) {  // a grey point gets its first camera colour
        n.coloured[k] = 1;
        n.rgb[3 * k] = colour.r;
        n.rgb[3 * k + 1] = colour.g;
        n.rgb[3 * k + 2] = colour.b;
        mark(n);
      }
      continue;
    }
    if (n.coloured.size() >= config_.max_node_points) continue;
    n.voxels.Insert(key, static_cast<std::uint32_t>(n.coloured.size()));
    n.xyz.insert(n.xyz.end(), {lx, ly, lz});
    n.rgb.insert(n.rgb.end(), {colour.r, colour.g, colour.b});
    n.coloured.push_back(seen ? 1 : 0);
    mark(n);
  }

  // Texture of the touched, observed cells: keep-best, the nearest unoccluded camera wins.
  const int T = config_.texture_px;
  const auto max_range = static_cast<float>(config_.max_texture_range_m);
  const auto half = static_cast<float>(cell_m_ / 2);
  const auto texel_m = static_cast<float>(size / T);
  for (Node* n : s.changed) {
    const Eigen::Vector2d o = NodeOrigin(n->key, size);
    for (const std::uint32_t c : n->touched) {
      if (n->count[c] < min_points) continue;
      const int cx = static_cast<int>(c) % cells_, cy = static_cast<int>(c) / cells_;
      const Eigen::Vector3f centre(static_cast<float>(o.x() + (cx + 0.5) * cell_m_),
                                   static_cast<float>(o.y() + (cy + 0.5) * cell_m_),
                                   static_cast<float>(n->origin_z + n->mean[c]));
      int best = -1;
      std::uint8_t best_q = n->cell_q[c];
      for (std::size_t k = 0; k < s.cams.size(); ++k) {
        const Cam& cam = s.cams[k];
        const std::uint8_t q = Quality((centre - cam.centre).norm(), max_range);
        if (q <= best_q || (centre - cam.centre).norm() > max_range) continue;
        const Eigen::Vector3f pc = cam.R * centre + cam.t;
        if (pc.z() < 0.5f) continue;
        float u, v;
        Project(cam, pc, u, v);
        if (!Inside(cam, u, v) || Occluded(cam, u, v, pc.z())) continue;
        best = static_cast<int>(k);
        best_q = q;
      }
      if (best < 0) continue;
      if (n->quality.empty()) {
        n->texel.assign(static_cast<std::size_t>(T) * static_cast<std::size_t>(T), kGrey);
        n->quality.assign(static_cast<std::size_t>(T) * static_cast<std::size_t>(T), 0);
      }
      const Cam& cam = s.cams[static_cast<std::size_t>(best)];
      // The cell as an affine map from metres (east, north) around its centre to pixels.
      float u0, v0, ux, vx, uy, vy;
      Project(cam, cam.R * centre + cam.t, u0, v0);
      Project(cam, cam.R * (centre + Eigen::Vector3f(half, 0, 0)) + cam.t, ux, vx);
      Project(cam, cam.R * (centre + Eigen::Vector3f(0, half, 0)) + cam.t, uy, vy);
      const float jxu = (ux - u0) / half, jxv = (vx - v0) / half;
      const float jyu = (uy - u0) / half, jyv = (vy - v0) / half;
      const int tu0 = s.cell_texel[static_cast<std::size_t>(cx)];
      const int tu1 = s.cell_texel[static_cast<std::size_t>(cx) + 1];
      // Rows count from the north edge: cell row cy (from the south) is texel rows T-1-...
      const int tv0 = T - s.cell_texel[static_cast<std::size_t>(cy) + 1];
      const int tv1 = T - s.cell_texel[static_cast<std::size_t>(cy)];
      std::uint8_t low = 255;
      for (int tv = tv0; tv < tv1; ++tv) {
        const float dy = static_cast<float>(o.y() + size - (tv + 0.5) * texel_m) - centre.y();
        for (int tu = tu0; tu < tu1; ++tu) {
          const float dx = static_cast<float>(o.x() + (tu + 0.5) * texel_m) - centre.x();
          const float u = u0 + jxu * dx + jyu * dy, v = v0 + jxv * dx + jyv * dy;
          const auto t = static_cast<std::size_t>(tv * T + tu);
          if (Inside(cam, u, v) && n->quality[t] < best_q) {
            n->texel[t] = Sample(cam, u, v);
            n->quality[t] = best_q;
          }
          low = std::min(low, n->quality[t]);
        }
      }
      n->cell_q[c] = low;
    }
  }
  for (const Node* n : s.changed) dirty.push_back(n->key);
  std::sort(dirty.begin(), dirty.end());
  return {};
}

bool TerrainBuilder::HasNode(NodeKey key) const { return nodes_.contains(key); }

std::vector<NodeKey> TerrainBuilder::Nodes() const {
  std::vector<NodeKey> keys;
  keys.reserve(nodes_.size());
  for (const auto& [key, n] : nodes_) keys.push_back(key);
  return keys;
}

void TerrainBuilder::DropNode(NodeKey key) { nodes_.erase(key); }

std::vector<std::uint8_t> TerrainBuilder::TexelQuality(NodeKey key) const {
  auto it = nodes_.find(key);
  return it == nodes_.end() ? std::vector<std::uint8_t>{} : it->second->quality;
}

TerrainNodeStats TerrainBuilder::Stats(NodeKey key) const {
  TerrainNodeStats st;
  auto it = nodes_.find(key);
  if (it == nodes_.end()) return st;
  const Node& n = *it->second;
  const auto min_points = static_cast<std::uint32_t>(std::max(1, config_.min_cell_points));
  for (std::uint32_t c : n.count) st.observed_cells += c >= min_points ? 1 : 0;
  st.triangles = 2 * st.observed_cells;
  st.points = static_cast<std::uint32_t>(n.coloured.size());
  for (std::uint8_t c : n.coloured) st.coloured_points += c;
  for (std::uint8_t q : n.quality) st.textured_px += q > 0 ? 1 : 0;
  // Vertices: the corners of observed cells.
  std::vector<std::uint8_t> used(static_cast<std::size_t>((cells_ + 1) * (cells_ + 1)), 0);
  for (int cy = 0; cy < cells_; ++cy) {
    for (int cx = 0; cx < cells_; ++cx) {
      if (n.count[static_cast<std::size_t>(cy * cells_ + cx)] < min_points) continue;
      for (int k = 0; k < 4; ++k) {
        used[static_cast<std::size_t>((cy + k / 2) * (cells_ + 1) + cx + k % 2)] = 1;
      }
    }
  }
  for (std::uint8_t u : used) st.vertices += u;
  return st;
}

Status TerrainBuilder::BuildView(NodeKey key, codec::MapNode& out) {
  auto it = nodes_.find(key);
  if (it == nodes_.end()) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("terrain node {}: not built", NodeName(key)));
  }
  const Node& n = *it->second;
  Scratch& s = *scratch_;
  const double size = config_.node_size_m;
  out.ix = key.ix;
  out.iy = key.iy;
  out.size_m = static_cast<float>(size);
  out.origin_z = n.origin_z;
  out.removed = false;
  out.point_xyz = n.xyz;
  out.point_rgb = n.rgb;
  out.vertices.clear();
  out.indices.clear();
  out.texture_jpeg.clear();
  // Mesh: a vertex at each corner of an observed cell, its height the mean of the observed cells
  // around it (in this node); two triangles per observed cell, none over holes.
  const auto min_points = static_cast<std::uint32_t>(std::max(1, config_.min_cell_points));
  const int nc = cells_ + 1;
  s.corner.assign(static_cast<std::size_t>(nc * nc), -1);
  s.corner_z.assign(static_cast<std::size_t>(nc * nc), 0.0f);
  s.corner_n.assign(static_cast<std::size_t>(nc * nc), 0);
  for (int cy = 0; cy < cells_; ++cy) {
    for (int cx = 0; cx < cells_; ++cx) {
      const auto c = static_cast<std::size_t>(cy * cells_ + cx);
      if (n.count[c] < min_points) continue;
      for (int k = 0; k < 4; ++k) {
        const auto v = static_cast<std::size_t>((cy + k / 2) * nc + cx + k % 2);
        s.corner_z[v] += n.mean[c];
        ++s.corner_n[v];
      }
    }
  }
  std::uint32_t nv = 0;
  for (int j = 0; j < nc; ++j) {
    for (int i = 0; i < nc; ++i) {
      const auto v = static_cast<std::size_t>(j * nc + i);
      if (s.corner_n[v] == 0) continue;
      s.corner[v] = static_cast<std::int32_t>(nv++);
      const auto x = static_cast<float>(i * cell_m_), y = static_cast<float>(j * cell_m_);
      out.vertices.insert(out.vertices.end(),
                          {x, y, s.corner_z[v] / s.corner_n[v], static_cast<float>(x / size),
                           static_cast<float>(1.0 - y / size)});
    }
  }
  for (int cy = 0; cy < cells_; ++cy) {
    for (int cx = 0; cx < cells_; ++cx) {
      if (n.count[static_cast<std::size_t>(cy * cells_ + cx)] < min_points) continue;
      const auto at = [&](int i, int j) {
        return static_cast<std::uint32_t>(s.corner[static_cast<std::size_t>(j * nc + i)]);
      };
      // Counter-clockwise seen from above (x east, y north).
      out.indices.insert(out.indices.end(), {at(cx, cy), at(cx + 1, cy), at(cx + 1, cy + 1),
                                             at(cx, cy), at(cx + 1, cy + 1), at(cx, cy + 1)});
    }
  }
  if (nv > 0 && !n.texel.empty()) {
    const int T = config_.texture_px;
    s.image = ColorImage(T, T);
    std::copy(n.texel.begin(), n.texel.end(), s.image.data());
    TELEMESH_ASSIGN_OR_RETURN(
        out.texture_jpeg,
        io::EncodeJpeg(ImageView<const Rgb8>(s.image.view()), config_.jpeg_quality));
  }
  return {};
}

Status TerrainBuilder::WriteView(NodeKey key, std::uint64_t node_version,
                                 std::vector<std::uint8_t>& out) {
  codec::MapNode view;
  TELEMESH_RETURN_IF_ERROR(BuildView(key, view));
  view.node_version = node_version;
  return codec::WriteMapNode(view, out);
}

Status TerrainBuilder::SaveState(NodeKey key, std::vector<std::uint8_t>& out) const {
  auto it = nodes_.find(key);
  if (it == nodes_.end()) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("terrain node {}: not built", NodeName(key)));
  }
  const Node& n = *it->second;
  const std::size_t nc = n.count.size(), nt = n.quality.size(), np = n.coloured.size();
  std::vector<std::uint8_t>& raw = scratch_->raw;
  raw.resize(nc * 12 + nt * 4 + np * 16);
  std::uint8_t* p = raw.data();
  for (std::size_t c = 0; c < nc; ++c) Store32(p + 4 * c, n.count[c]);
  p += 4 * nc;
  for (std::size_t c = 0; c < nc; ++c) StoreF32(p + 4 * c, n.mean[c]);
  p += 4 * nc;
  for (std::size_t c = 0; c < nc; ++c) StoreF32(p + 4 * c, n.var[c]);
  p += 4 * nc;
  if (nt > 0) std::memcpy(p, n.texel.data(), 3 * nt);  // memcpy's pointers must not be null
  p += 3 * nt;
  if (nt > 0) std::memcpy(p, n.quality.data(), nt);
  p += nt;
  for (std::size_t k = 0; k < 3 * np; ++k) StoreF32(p + 4 * k, n.xyz[k]);
  p += 12 * np;
  if (np > 0) std::memcpy(p, n.rgb.data(), 3 * np);
  p += 3 * np;
  if (np > 0) std::memcpy(p, n.coloured.data(), np);
  // zstd at level 1: a state is written for every node a scan changes, so its compression is on
  // the reconstruction's critical path (zlib at level 6 took most of a scan's time).
  out.assign(kStateHeaderSize + ZSTD_compressBound(raw.size()), 0);
  if (!scratch_->cctx) {
    scratch_->cctx.reset(ZSTD_createCCtx());
    if (!scratch_->cctx)
      return MakeError(ErrorCode::kInternal, "terrain node state: no zstd context");
    ZSTD_CCtx_setParameter(scratch_->cctx.get(), ZSTD_c_compressionLevel, 1);
    ZSTD_CCtx_setParameter(scratch_->cctx.get(), ZSTD_c_checksumFlag, 1);
  }
  const std::size_t stored = ZSTD_compress2(scratch_->cctx.get(), out.data() + kStateHeaderSize,
                                            out.size() - kStateHeaderSize, raw.data(), raw.size());
  if (ZSTD_isError(stored) != 0) {
    return MakeError(ErrorCode::kInternal,
                     std::string("terrain node state: zstd: ") + ZSTD_getErrorName(stored));
  }
  out.resize(kStateHeaderSize + stored);
  std::uint8_t* h = out.data();
  Store32(h, kStateMagic);
  h[4] = kStateVersion;
  h[5] = nt > 0 ? 1 : 0;  // bit 0: the node has a texture
  Store32(h + 8, static_cast<std::uint32_t>(key.ix));
  Store32(h + 12, static_cast<std::uint32_t>(key.iy));
  StoreF64(h + 16, config_.node_size_m);
  StoreF64(h + 24, cell_m_);
  Store32(h + 32, static_cast<std::uint32_t>(cells_));
  Store32(h + 36, static_cast<std::uint32_t>(config_.texture_px));
  StoreF64(h + 40, config_.point_voxel_m);
  StoreF64(h + 48, n.origin_z);
  Store32(h + 56, static_cast<std::uint32_t>(np));
  Store32(h + 60, static_cast<std::uint32_t>(raw.size()));
  Store32(h + 64, static_cast<std::uint32_t>(stored));
  return {};
}

Status TerrainBuilder::LoadState(std::span<const std::uint8_t> state) {
  if (state.size() < kStateHeaderSize) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("terrain node state: {} bytes is shorter than its {}-byte header",
                                 state.size(), kStateHeaderSize));
  }
  const std::uint8_t* h = state.data();
  if (Load32(h) != kStateMagic) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("terrain node state: magic: 0x{:08X} is not 0x{:08X} (\"TMTS\")",
                                 Load32(h), kStateMagic));
  }
  if (h[4] != kStateVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("terrain node state: version: {} is not {}", h[4], kStateVersion));
  }
  const NodeKey key{static_cast<std::int32_t>(Load32(h + 8)),
                    static_cast<std::int32_t>(Load32(h + 12))};
  const double node_size = LoadF64(h + 16), cell = LoadF64(h + 24), voxel = LoadF64(h + 40);
  const std::uint32_t cells = Load32(h + 32), tex = Load32(h + 36);
  if (node_size != config_.node_size_m || cell != cell_m_ ||
      cells != static_cast<std::uint32_t>(cells_) ||
      tex != static_cast<std::uint32_t>(config_.texture_px) || voxel != config_.point_voxel_m) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("terrain node state {}: made with node_size_m {}, cell_m {} ({} "
                    "cells), texture_px {}, point_voxel_m {}; this builder has {}, {} "
                    "({}), {}, {}",
                    NodeName(key), node_size, cell, cells, tex, voxel, config_.node_size_m, cell_m_,
                    cells_, config_.texture_px, config_.point_voxel_m));
  }
  const double origin_z = LoadF64(h + 48);
  if (!std::isfinite(origin_z))
    return StateError(key, fmt::format("origin_z: {} is not finite", origin_z));
  const std::uint32_t np = Load32(h + 56), raw_size = Load32(h + 60), stored = Load32(h + 64);
  if (np > config_.max_node_points) {
    return StateError(
        key, fmt::format("points: {} exceeds max_node_points {}", np, config_.max_node_points));
  }
  const std::size_t nc = static_cast<std::size_t>(cells_) * static_cast<std::size_t>(cells_);
  if ((h[5] & ~1u) != 0 || h[6] != 0 || h[7] != 0) {
    return StateError(
        key, fmt::format("flags: 0x{:02X} {:02X} {:02X} are not 0 or 1 0 0", h[5], h[6], h[7]));
  }
  const std::size_t nt = (h[5] & 1) != 0 ? static_cast<std::size_t>(tex) * tex : 0;
  const std::size_t want = nc * 12 + nt * 4 + static_cast<std::size_t>(np) * 16;
  if (raw_size != want) {
    return StateError(key,
                      fmt::format("raw_size: {} is not the {} bytes of {} cells, {} texels and "
                                  "{} points",
                                  raw_size, want, nc, nt, np));
  }
  if (stored != state.size() - kStateHeaderSize) {
    return StateError(key, fmt::format("stored_size: {} but {} bytes follow the header", stored,
                                       state.size() - kStateHeaderSize));
  }
  std::vector<std::uint8_t>& raw = scratch_->raw;
  raw.resize(raw_size);
  const std::size_t got =
      ZSTD_decompress(raw.data(), raw.size(), state.data() + kStateHeaderSize, stored);
  if (ZSTD_isError(got) != 0 || got != raw_size) {
    return StateError(
        key, fmt::format("the zstd body of {} bytes does not decompress to raw_size {}", stored,
                         raw_size));
  }
  auto node = std::make_unique<Node>();
  Node& n = *node;
  n.key = key;
  n.origin_z = origin_z;
  const std::uint8_t* p = raw.data();
  n.count.resize(nc);
  n.mean.resize(nc);
  n.var.resize(nc);
  for (std::size_t c = 0; c < nc; ++c) n.count[c] = Load32(p + 4 * c);
  p += 4 * nc;
  for (std::size_t c = 0; c < nc; ++c) n.mean[c] = LoadF32(p + 4 * c);
  p += 4 * nc;
  for (std::size_t c = 0; c < nc; ++c) n.var[c] = LoadF32(p + 4 * c);
  p += 4 * nc;
  for (std::size_t c = 0; c < nc; ++c) {
    if (!std::isfinite(n.mean[c]) || !(n.var[c] >= 0) || !std::isfinite(n.var[c])) {
      return StateError(key, fmt::format("cell {}: height {} / variance {} is not finite", c,
                                         n.mean[c], n.var[c]));
    }
  }
  n.texel.resize(nt);
  if (nt > 0) std::memcpy(n.texel.data(), p, 3 * nt);
  p += 3 * nt;
  n.quality.assign(p, p + nt);
  p += nt;
  n.xyz.resize(3 * static_cast<std::size_t>(np));
  for (std::size_t k = 0; k < n.xyz.size(); ++k) n.xyz[k] = LoadF32(p + 4 * k);
  p += 12 * static_cast<std::size_t>(np);
  n.rgb.assign(p, p + 3 * static_cast<std::size_t>(np));
  p += 3 * static_cast<std::size_t>(np);
  n.coloured.assign(p, p + np);
  const auto inv_voxel = static_cast<float>(1.0 / config_.point_voxel_m);
  const auto fsize = static_cast<float>(config_.node_size_m);
  for (std::uint32_t k = 0; k < np; ++k) {
    const float x = n.xyz[3 * k], y = n.xyz[3 * k + 1], z = n.xyz[3 * k + 2];
    if (!(x >= 0 && x <= fsize && y >= 0 && y <= fsize) || !std::isfinite(z)) {
      return StateError(key,
                        fmt::format("points[{}]: ({}, {}, {}) is outside the node", k, x, y, z));
    }
    if (n.coloured[k] > 1)
      return StateError(
          key, fmt::format("points[{}]: coloured flag {} is not 0 or 1", k, n.coloured[k]));
    const std::uint64_t vk = VoxelKey(x, y, z, inv_voxel);
    if (n.voxels.Find(vk) != nullptr) {
      return StateError(key, fmt::format("points[{}]: shares its voxel with an earlier point", k));
    }
    n.voxels.Insert(vk, k);
  }
  // Derived: the lowest texel quality per cell.
  const Scratch& s = *scratch_;
  const int T = nt > 0 ? config_.texture_px : 0;
  n.cell_q.assign(nc, nt > 0 ? 255 : 0);
  for (int tv = 0; tv < T; ++tv) {
    const int cy = s.texel_cell[static_cast<std::size_t>(T - 1 - tv)];
    for (int tu = 0; tu < T; ++tu) {
      auto& q = n.cell_q[static_cast<std::size_t>(cy * cells_ +
                                                  s.texel_cell[static_cast<std::size_t>(tu)])];
      q = std::min(q, n.quality[static_cast<std::size_t>(tv * T + tu)]);
    }
  }
  n.stamp.assign(nc, 0);
  nodes_[key] = std::move(node);
  return {};
}

}  // namespace telemesh::fleet
