#include "telemesh/texture/view_texture.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>

#include "telemesh/texture/sampling.hpp"

namespace telemesh::texture {
namespace {

std::size_t CameraIndex(const ColorView& v, std::size_t position) {
  return v.camera_index == kNoCamera ? position : v.camera_index;
}

}  // namespace

namespace detail {

void ComputeVisibility(const TriangleMesh& mesh, std::span<const ColorView> views,
                       std::span<const PreparedView> prep, const VertexColorConfig& config,
                       const Parallel& pool, std::vector<std::uint8_t>& seen) {
  const std::size_t nv = mesh.positions.size(), nc = views.size();
  seen.resize(nv * nc);
  pool.For(0, static_cast<std::int64_t>(nv), 2048, [&](std::int64_t b, std::int64_t e) {
    for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
      for (std::size_t k = 0; k < nc; ++k) {
        const ViewSample s =
            SampleView(views[k], prep[k], mesh.positions[i], mesh.normals[i], config);
        seen[i * nc + k] = s.visible ? 1 : (s.in_image ? 2 : 0);
      }
    }
  });
}

std::size_t ChooseViews(const TriangleMesh& mesh, std::span<const PreparedView> prep,
                        const VertexColorConfig& config, const Parallel& pool,
                        ViewTextureScratch& scratch) {
  const std::size_t nt = mesh.triangles.size(), nc = prep.size();
  const std::vector<std::uint8_t>& seen = scratch.seen;
  // Seed 000 §2.5: the texture is assigned per triangle, from the view that sees it best. The
  // scores of every view that sees the whole triangle are kept for the smoothing below.
  std::vector<std::uint8_t>& choice = scratch.choice;
  choice.resize(nt);
  const bool smooth = config.seam_weight > 0 && nc > 1;
  std::vector<float>& scores = scratch.scores;
  if (smooth) scores.assign(nt * nc, -1.0f);
  const bool square = config.angle_power == 2.0f;
  const std::size_t seen_count = pool.Reduce(
      0, static_cast<std::int64_t>(nt), 2048, std::size_t{0},
      [&](std::int64_t b, std::int64_t e, std::size_t count) {
        for (auto t = static_cast<std::size_t>(b); t < static_cast<std::size_t>(e); ++t) {
          const Triangle& tri = mesh.triangles[t];
          const std::uint8_t* s0 = &seen[tri[0] * nc];
          const std::uint8_t* s1 = &seen[tri[1] * nc];
          const std::uint8_t* s2 = &seen[tri[2] * nc];
          const Eigen::Vector3f& a = mesh.positions[tri[0]];
          const Eigen::Vector3f ab = mesh.positions[tri[1]] - a, ac = mesh.positions[tri[2]] - a;
          const Eigen::Vector3f fn = ab.cross(ac).normalized();
          const Eigen::Vector3f centroid = a + (ab + ac) / 3.0f;
          float best = -1, best_fallback = -1;
          std::size_t pick = 0, pick_fallback = 0;
          for (std::size_t k = 0; k < nc; ++k) {
            if (s0[k] == 0 || s1[k] == 0 || s2[k] == 0) continue;
            const Eigen::Vector3f ray = prep[k].centre - centroid;
            const float d2 = std::max(ray.squaredNorm(), 1e-12f);
            const float cos = std::max(fn.dot(ray) / std::sqrt(d2), 0.0f);
            const float score = (square ? cos * cos : std::pow(cos, config.angle_power)) / d2;
            if (s0[k] == 1 && s1[k] == 1 && s2[k] == 1) {
              if (smooth) scores[t * nc + k] = score;
              if (score > best) {
                best = score;
                pick = k;
              }
            }
            if (score > best_fallback) {
              best_fallback = score;
              pick_fallback = k;
            }
          }
          if (best >= 0) {
            ++count;
          } else {
            pick = pick_fallback;
          }
          choice[t] = static_cast<std::uint8_t>(pick);
        }
        return count;
      },
      [](std::size_t x, std::size_t y) { return x + y; });
  if (smooth) SmoothViewChoice(mesh, scores, nc, config.seam_weight, choice, scratch);
  return seen_count;
}

void SmoothViewChoice(const TriangleMesh& mesh, std::span<const float> scores, std::size_t nc,
                      float seam_weight, std::vector<std::uint8_t>& choice,
                      ViewTextureScratch& scratch) {
  // A Potts labelling (Lempitsky & Ivanov 2007; Waechter et al. 2014 solve it by graph cuts) by
  // iterated conditional modes: each triangle seen whole by two or more views takes the view that
  // minimizes (1 - score / best score) + seam_weight * (the fraction of the triangles sharing its
  // corners that use another view). Three sweeps; triangles only one view sees keep it.
  const std::size_t nv = mesh.positions.size(), nt = mesh.triangles.size();
  std::vector<std::uint32_t>& open = scratch.open;  // triangles with a choice to make
  open.clear();
  for (std::size_t t = 0; t < nt; ++t) {
    int views = 0;
    for (std::size_t k = 0; k < nc; ++k) views += scores[t * nc + k] > 0;
    if (views >= 2) open.push_back(static_cast<std::uint32_t>(t));
  }
  if (open.empty()) return;
  // The triangles around each vertex (compressed rows; `around` is filled back to front).
  std::vector<std::uint32_t>&start = scratch.start, &around = scratch.around;
  start.assign(nv + 1, 0);
  for (const Triangle& tri : mesh.triangles)
    for (const std::uint32_t v : tri) ++start[v + 1];
  for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
  around.resize(start[nv]);
  for (std::size_t t = nt; t-- > 0;)
    for (const std::uint32_t v : mesh.triangles[t])
      around[--start[v + 1]] = static_cast<std::uint32_t>(t);
  // start[v + 1] now holds the first of v's entries: shift back to start[v].
  for (std::size_t v = 0; v < nv; ++v) start[v] = start[v + 1];
  start[nv] = static_cast<std::uint32_t>(around.size());
  std::array<float, 256> other{};
  for (int sweep = 0; sweep < 3; ++sweep) {
    bool changed = false;
    for (const std::uint32_t t : open) {
      float best_score = 0;
      for (std::size_t k = 0; k < nc; ++k) best_score = std::max(best_score, scores[t * nc + k]);
      // How many neighbours use each view.
      std::fill(other.begin(), other.begin() + static_cast<std::ptrdiff_t>(nc), 0.0f);
      float neighbours = 0;
      for (const std::uint32_t v : mesh.triangles[t]) {
        for (std::uint32_t i = start[v]; i < start[v + 1]; ++i) {
          if (around[i] == t) continue;
          other[choice[around[i]]] += 1;
          neighbours += 1;
        }
      }
      std::uint8_t pick = choice[t];
      float pick_cost = std::numeric_limits<float>::max();
      for (std::size_t k = 0; k < nc; ++k) {
        const float s = scores[t * nc + k];
        if (s <= 0) continue;
        const float seam = neighbours > 0 ? (neighbours - other[k]) / neighbours : 0.0f;
        const float cost = (1.0f - s / best_score) + seam_weight * seam;
        if (cost < pick_cost) {
          pick_cost = cost;
          pick = static_cast<std::uint8_t>(k);
        }
      }
      changed = changed || pick != choice[t];
      choice[t] = pick;
    }
    if (!changed) break;
  }
}

}  // namespace detail

TileLayout MakeTileLayout(std::span<const PinholeIntrinsics> color_intrinsics) {
  TileLayout l;
  const int n = static_cast<int>(color_intrinsics.size());
  if (n == 0) return l;
  for (const PinholeIntrinsics& k : color_intrinsics) {
    l.tile_width = std::max(l.tile_width, k.width);
    l.tile_height = std::max(l.tile_height, k.height);
  }
  l.columns = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(n)) - 1e-9));
  l.rows = (n + l.columns - 1) / l.columns;
  return l;
}

std::vector<UvCamera> UvCamerasFromRig(const Rig& rig, const Transform3d& T_world_rig) {
  std::vector<UvCamera> out;
  out.reserve(rig.size());
  for (const SensorCalibration& s : rig.sensors) {
    out.push_back({s.color_camera, T_world_rig * s.T_rig_depth * s.T_color_depth.Inverse()});
  }
  return out;
}

namespace {

// ViewUv with the camera's world-to-colour transform given: the sender and the receiver both call
// this, so their UVs agree to the last bit for the same pose.
Eigen::Vector2f ProjectUv(const CameraModel& camera, const Transform3d& T_color_world,
                          std::size_t index, const TileLayout& layout,
                          const Eigen::Vector3f& p_world) {
  const PinholeIntrinsics& k = camera.intrinsics;
  const Eigen::Vector3d pc = T_color_world * p_world.cast<double>();
  // Seed 002 Algorithm 1: u = x f / z + c (here through the lens distortion), then over the size.
  Eigen::Vector2d px(0, 0);
  if (pc.z() > 1e-9) px = camera.Project(pc);
  px.x() = std::clamp(px.x(), 0.0, static_cast<double>(k.width - 1));
  px.y() = std::clamp(px.y(), 0.0, static_cast<double>(k.height - 1));
  const int col = static_cast<int>(index) % std::max(layout.columns, 1);
  const int row = static_cast<int>(index) / std::max(layout.columns, 1);
  const double x = col * layout.tile_width + px.x() + 0.5;
  const double y = row * layout.tile_height + px.y() + 0.5;
  return {static_cast<float>(x / layout.width()), static_cast<float>(y / layout.height())};
}

// A view's crop as it grows: the box of its vertices' texel positions.
struct TexelBox {
  float x0 = std::numeric_limits<float>::max(), y0 = std::numeric_limits<float>::max();
  float x1 = std::numeric_limits<float>::lowest(), y1 = std::numeric_limits<float>::lowest();
  void Add(float x, float y) {
    x0 = std::min(x0, x);
    y0 = std::min(y0, y);
    x1 = std::max(x1, x);
    y1 = std::max(y1, y);
  }
  void Add(const TexelBox& o) {
    x0 = std::min(x0, o.x0);
    y0 = std::min(y0, o.y0);
    x1 = std::max(x1, o.x1);
    y1 = std::max(y1, o.y1);
  }
};
constexpr std::size_t kBoxViews = 8;  // views whose boxes the parallel UV pass keeps
struct TexelBoxes {
  std::array<TexelBox, kBoxViews> box;
};

// The crop of a box of texel positions (tile-relative): the bilinear taps floor(x) and floor(x) +
// 1 of every position, kCropPadding more on each side, inside a w x h image.
PixelRect CropOf(const TexelBox& b, int w, int h) {
  if (b.x1 < b.x0) return {};
  const auto lo = [](float v) { return static_cast<int>(std::floor(v)) - kCropPadding; };
  const auto hi = [](float v) { return static_cast<int>(std::floor(v)) + 2 + kCropPadding; };
  return {std::clamp(lo(b.x0), 0, w), std::clamp(lo(b.y0), 0, h), std::clamp(hi(b.x1), 0, w),
          std::clamp(hi(b.y1), 0, h)};
}

// A view's gain as a table per channel, and whether every table is the identity.
struct GainLut {
  std::array<std::array<std::uint8_t, 256>, 3> c;
  bool identity = true;
};

// n black pixels (a memset: std::fill of 3-byte pixels runs a pixel at a time). Rgb8 is
// trivially copyable and all-zero bytes are its value {0, 0, 0}.
void Blacken(Rgb8* out, int n) {
  if (n > 0) std::memset(static_cast<void*>(out), 0, static_cast<std::size_t>(n) * sizeof(Rgb8));
}

// out[x] = lut(in[x]) per channel; a plain copy when the tables are the identity.
void CopyRow(const Rgb8* in, Rgb8* out, int n, const GainLut& lut) {
  if (lut.identity) {
    std::memcpy(out, in, static_cast<std::size_t>(n) * sizeof(Rgb8));
    return;
  }
  for (int x = 0; x < n; ++x) out[x] = {lut.c[0][in[x].r], lut.c[1][in[x].g], lut.c[2][in[x].b]};
}

}  // namespace

Eigen::Vector2f ViewUv(const UvCamera& camera, std::size_t index, const TileLayout& layout,
                       const Eigen::Vector3f& p_world) {
  return ProjectUv(camera.color_camera, camera.T_world_color.Inverse(), index, layout, p_world);
}

Status ComputeReceiverUvs(TriangleMesh& mesh, std::span<const UvCamera> cameras) {
  if (mesh.source_camera.size() != mesh.positions.size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("receiver UVs: source_camera has {} entries for {} vertices",
                                 mesh.source_camera.size(), mesh.positions.size()));
  }
  std::vector<PinholeIntrinsics> sizes;
  std::vector<Transform3d> T_color_world;
  for (const UvCamera& c : cameras) {
    sizes.push_back(c.color_camera.intrinsics);
    T_color_world.push_back(c.T_world_color.Inverse());
  }
  const TileLayout layout = MakeTileLayout(sizes);
  mesh.uvs.resize(mesh.positions.size());
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    const std::uint8_t c = mesh.source_camera[i];
    if (c == kNoCamera) {
      mesh.uvs[i] = Eigen::Vector2f::Zero();
      continue;
    }
    if (c >= cameras.size()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("receiver UVs: vertex {} has source_camera {} but there are {} "
                                   "cameras",
                                   i, c, cameras.size()));
    }
    mesh.uvs[i] =
        ProjectUv(cameras[c].color_camera, T_color_world[c], c, layout, mesh.positions[i]);
  }
  return {};
}

namespace detail {

ViewTextureStats TextureFromVisibility(TriangleMesh& mesh, std::span<const ColorView> views,
                                       std::span<const PreparedView> prep,
                                       const TileLayout& layout_in, const VertexColorConfig& config,
                                       const Parallel& pool, ColorImage& texture,
                                       ViewTextureScratch& scratch) {
  ViewTextureStats stats;
  const std::size_t nv = mesh.positions.size(), nt = mesh.triangles.size(), nc = views.size();
  if (nc == 0 || nv == 0) return stats;
  std::size_t max_index = 0;
  for (std::size_t k = 0; k < nc; ++k) max_index = std::max(max_index, CameraIndex(views[k], k));
  TileLayout layout = layout_in;
  if (layout.columns == 0) {
    std::vector<PinholeIntrinsics> sizes(max_index + 1);
    for (std::size_t k = 0; k < nc; ++k) {
      sizes[CameraIndex(views[k], k)] = views[k].color_camera->intrinsics;
    }
    layout = MakeTileLayout(sizes);
  }
  stats.triangles_seen = ChooseViews(mesh, prep, config, pool, scratch);
  const std::vector<std::uint8_t>& choice = scratch.choice;

  // One output vertex per (vertex, camera) pair that some triangle uses, numbered in the order
  // the triangles first reach them (serial, so the numbering does not depend on the threads).
  std::vector<std::int32_t>& remap = scratch.remap;
  remap.assign(nv * nc, -1);
  std::vector<std::uint32_t>& origin = scratch.origin;
  std::vector<std::uint8_t>& origin_view = scratch.origin_view;
  origin.clear();
  origin_view.clear();
  for (std::size_t t = 0; t < nt; ++t) {
    const std::size_t k = choice[t];
    if (const std::size_t index = CameraIndex(views[k], k); index < 8) {
      ++stats.triangles_per_camera[index];
    }
    for (std::uint32_t& v : mesh.triangles[t]) {
      std::int32_t& r = remap[v * nc + k];
      if (r < 0) {
        r = static_cast<std::int32_t>(origin.size());
        origin.push_back(v);
        origin_view.push_back(static_cast<std::uint8_t>(k));
      }
      v = static_cast<std::uint32_t>(r);
    }
  }
  const std::size_t n_out = origin.size();
  stats.vertices_added = n_out > nv ? n_out - nv : 0;

  // Positions, normals and UVs of the split vertices, and each view's box of texel positions.
  std::vector<Eigen::Vector3f>&positions = scratch.positions, &normals = scratch.normals;
  positions.resize(n_out);
  normals.resize(n_out);
  mesh.uvs.resize(n_out);
  mesh.source_camera.resize(n_out);
  std::vector<Transform3d> T_color_world(nc);
  for (std::size_t k = 0; k < nc; ++k) T_color_world[k] = views[k].T_world_color.Inverse();
  const auto tex_w = static_cast<float>(layout.width()),
             tex_h = static_cast<float>(layout.height());
  std::array<float, kBoxViews> tile_x{}, tile_y{};
  for (std::size_t k = 0; k < std::min(nc, kBoxViews); ++k) {
    const int index = static_cast<int>(CameraIndex(views[k], k));
    tile_x[k] = static_cast<float>((index % layout.columns) * layout.tile_width);
    tile_y[k] = static_cast<float>((index / layout.columns) * layout.tile_height);
  }
  const TexelBoxes boxes = pool.Reduce(
      0, static_cast<std::int64_t>(n_out), 4096, TexelBoxes{},
      [&](std::int64_t b, std::int64_t e, TexelBoxes acc) {
        for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
          positions[i] = mesh.positions[origin[i]];
          normals[i] = mesh.normals[origin[i]];
          const std::size_t k = origin_view[i];
          const std::size_t index = CameraIndex(views[k], k);
          mesh.source_camera[i] = static_cast<std::uint8_t>(index);
          const Eigen::Vector2f uv =
              ProjectUv(*views[k].color_camera, T_color_world[k], index, layout, positions[i]);
          mesh.uvs[i] = uv;
          // Where a bilinear sampler reads it: u W - 0.5 (pixel centres at integers).
          if (k < kBoxViews) {
            acc.box[k].Add(uv.x() * tex_w - 0.5f - tile_x[k], uv.y() * tex_h - 0.5f - tile_y[k]);
          }
        }
        return acc;
      },
      [](TexelBoxes a, const TexelBoxes& b) {
        for (std::size_t k = 0; k < kBoxViews; ++k) a.box[k].Add(b.box[k]);
        return a;
      });
  mesh.positions.swap(positions);
  mesh.normals.swap(normals);
  mesh.colors.clear();

  stats.crops.resize(nc);
  std::vector<TexelBox> large_boxes;
  if (nc > kBoxViews) {  // the rest of a large rig's boxes, serially
    large_boxes.resize(nc);
    for (std::size_t i = 0; i < n_out; ++i) {
      const std::size_t k = origin_view[i];
      if (k < kBoxViews) continue;
      const int index = static_cast<int>(CameraIndex(views[k], k));
      large_boxes[k].Add(mesh.uvs[i].x() * tex_w - 0.5f -
                             static_cast<float>((index % layout.columns) * layout.tile_width),
                         mesh.uvs[i].y() * tex_h - 0.5f -
                             static_cast<float>((index / layout.columns) * layout.tile_height));
    }
  }
  for (std::size_t k = 0; k < nc; ++k) {
    const ColorImage& src = *views[k].color;
    const TexelBox& box = k < kBoxViews ? boxes.box[k] : large_boxes[k];
    stats.crops[k] = {static_cast<std::uint8_t>(CameraIndex(views[k], k)),
                      CropOf(box, std::min(src.width(), layout.tile_width),
                             std::min(src.height(), layout.tile_height))};
  }

  // The tiled texture: each view's crop through a lookup table per channel (its gain), black
  // around it. A texture that arrives empty is all black once resized (std::vector value-
  // initializes the pixels it adds), so only the crops are written. One that comes back as this
  // scratch left it (same pixels, same size) is black outside last frame's crops, so only the
  // parts of those that this frame's crops do not cover are cleared. Otherwise every pixel is
  // written.
  const bool black = texture.empty();
  const std::size_t tiles = static_cast<std::size_t>(layout.columns * layout.rows);
  const bool reused =
      !black && texture.width() == layout.width() && texture.height() == layout.height() &&
      static_cast<const void*>(texture.data()) == scratch.last_texture &&
      scratch.last_width == layout.width() && scratch.last_height == layout.height() &&
      scratch.last_tile_crop.size() == tiles;
  texture.Resize(layout.width(), layout.height());
  std::vector<std::int32_t>& tile_view = scratch.tile_view;
  tile_view.assign(tiles, -1);
  for (std::size_t k = 0; k < nc; ++k) {
    const std::size_t index = CameraIndex(views[k], k);
    if (index < tile_view.size()) tile_view[index] = static_cast<std::int32_t>(k);
  }
  if (!reused) scratch.last_tile_crop.assign(tiles, PixelRect{});
  std::vector<GainLut> lut(nc);
  for (std::size_t k = 0; k < nc; ++k) {
    for (int c = 0; c < 3; ++c)
      for (int x = 0; x < 256; ++x) {
        const auto q = static_cast<std::uint8_t>(
            std::lround(std::clamp(static_cast<float>(x) * views[k].gain[c], 0.0f, 255.0f)));
        lut[k].c[static_cast<std::size_t>(c)][static_cast<std::size_t>(x)] = q;
        lut[k].identity = lut[k].identity && q == x;
      }
  }
  const int tw = layout.tile_width;
  pool.For(0, layout.height(), 32, [&](std::int64_t b, std::int64_t e) {
    for (auto y = static_cast<int>(b); y < static_cast<int>(e); ++y) {
      Rgb8* row = texture.Row(y).data();
      const int tile_row = y / layout.tile_height, ty = y - tile_row * layout.tile_height;
      for (int col = 0; col < layout.columns; ++col) {
        Rgb8* out = row + col * tw;
        const std::int32_t k = tile_view[static_cast<std::size_t>(tile_row * layout.columns + col)];
        const PixelRect r = k >= 0 ? stats.crops[static_cast<std::size_t>(k)].rect : PixelRect{};
        const bool in_crop = !r.empty() && ty >= r.y0 && ty < r.y1;
        if (reused) {
          // Clear what last frame's crop wrote on this row outside this frame's.
          const PixelRect& p =
              scratch.last_tile_crop[static_cast<std::size_t>(tile_row * layout.columns + col)];
          if (!p.empty() && ty >= p.y0 && ty < p.y1) {
            if (!in_crop) {
              Blacken(out + p.x0, p.width());
            } else {
              Blacken(out + p.x0, std::min(p.x1, r.x0) - p.x0);
              const int from = std::max(p.x0, r.x1);
              Blacken(out + from, p.x1 - from);
            }
          }
        } else if (!black) {
          if (!in_crop) {
            Blacken(out, tw);
          } else {
            Blacken(out, r.x0);
            Blacken(out + r.x1, tw - r.x1);
          }
        }
        if (!in_crop) continue;
        const auto kk = static_cast<std::size_t>(k);
        CopyRow(views[kk].color->Row(ty).data() + r.x0, out + r.x0, r.width(), lut[kk]);
      }
    }
  });
  for (std::size_t t = 0; t < tiles; ++t) {
    const std::int32_t k = tile_view[t];
    scratch.last_tile_crop[t] =
        k >= 0 ? stats.crops[static_cast<std::size_t>(k)].rect : PixelRect{};
  }
  scratch.last_texture = texture.data();
  scratch.last_width = layout.width();
  scratch.last_height = layout.height();
  return stats;
}

}  // namespace detail

ViewTextureStats TextureFromViews(TriangleMesh& mesh, std::span<const ColorView> views,
                                  const TileLayout& layout, const VertexColorConfig& config,
                                  const Parallel& pool, ColorImage& texture,
                                  ViewTextureScratch& scratch) {
  if (mesh.normals.size() != mesh.positions.size()) mesh.ComputeVertexNormals();
  if (views.empty() || mesh.positions.empty()) return {};
  std::vector<detail::PreparedView> prep;
  detail::PrepareViews(views, prep);
  detail::ComputeVisibility(mesh, views, prep, config, pool, scratch.seen);
  return detail::TextureFromVisibility(mesh, views, prep, layout, config, pool, texture, scratch);
}

ViewTextureStats TextureFromViews(TriangleMesh& mesh, std::span<const ColorView> views,
                                  const TileLayout& layout, const VertexColorConfig& config,
                                  const Parallel& pool, ColorImage& texture) {
  ViewTextureScratch scratch;
  return TextureFromViews(mesh, views, layout, config, pool, texture, scratch);
}

void CropRectsInTexture(std::span<const TextureCrop> crops, const TileLayout& layout, int factor,
                        std::vector<PixelRect>& rects) {
  rects.clear();
  const int f = std::max(factor, 1);
  for (const TextureCrop& c : crops) {
    if (c.rect.empty() || c.camera == kNoCamera || layout.columns <= 0) {
      rects.push_back({});
      continue;
    }
    const int tx = (c.camera % layout.columns) * layout.tile_width;
    const int ty = (c.camera / layout.columns) * layout.tile_height;
    rects.push_back({(tx + c.rect.x0) / f, (ty + c.rect.y0) / f, (tx + c.rect.x1 + f - 1) / f,
                     (ty + c.rect.y1 + f - 1) / f});
  }
}

void DownsampleTexture(const ColorImage& texture, int factor, std::span<const PixelRect> rects,
                       ColorImage& out) {
  const int f = std::max(factor, 1);
  const int w = (texture.width() + f - 1) / f, h = (texture.height() + f - 1) / f;
  if (out.width() != w || out.height() != h) out.Resize(w, h);
  out.Fill(Rgb8{0, 0, 0});
  for (const PixelRect& r : rects) {
    const int x0 = std::max(r.x0, 0), y0 = std::max(r.y0, 0);
    const int x1 = std::min(r.x1, w), y1 = std::min(r.y1, h);
    for (int y = y0; y < y1; ++y) {
      const int sy0 = y * f, sy1 = std::min(sy0 + f, texture.height());
      for (int x = x0; x < x1; ++x) {
        const int sx0 = x * f, sx1 = std::min(sx0 + f, texture.width());
        int sum[3] = {0, 0, 0};
        for (int sy = sy0; sy < sy1; ++sy) {
          for (int sx = sx0; sx < sx1; ++sx) {
            const Rgb8 p = texture(sx, sy);
            sum[0] += p.r;
            sum[1] += p.g;
            sum[2] += p.b;
          }
        }
        const int n = (sy1 - sy0) * (sx1 - sx0);
        out(x, y) = Rgb8{static_cast<std::uint8_t>((sum[0] + n / 2) / n),
                         static_cast<std::uint8_t>((sum[1] + n / 2) / n),
                         static_cast<std::uint8_t>((sum[2] + n / 2) / n)};
      }
    }
  }
}

}  // namespace telemesh::texture
