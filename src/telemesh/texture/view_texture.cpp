#include "telemesh/texture/view_texture.hpp"

#include <algorithm>
#include <array>
#include <cmath>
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

std::size_t ChooseViews(const TriangleMesh& mesh, std::span<const ColorView> views,
                        std::span<const PreparedView> prep, const VertexColorConfig& config,
                        const Parallel& pool, std::vector<std::uint8_t>& choice) {
  const std::size_t nv = mesh.positions.size(), nt = mesh.triangles.size(), nc = views.size();
  // Per vertex and view: visible by the depth test (1), only inside the image (2), or neither (0).
  std::vector<std::uint8_t> seen(nv * nc, 0);
  pool.For(0, static_cast<std::int64_t>(nv), 2048, [&](std::int64_t b, std::int64_t e) {
    for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
      for (std::size_t k = 0; k < nc; ++k) {
        const detail::ViewSample s =
            detail::SampleView(views[k], prep[k], mesh.positions[i], mesh.normals[i], config);
        seen[i * nc + k] = s.visible ? 1 : (s.in_image ? 2 : 0);
      }
    }
  });

  // Seed 000 §2.5: the texture is assigned per triangle, from the view that sees it best. The
  // scores of every view that sees the whole triangle are kept for the smoothing below.
  choice.assign(nt, 0);
  const bool smooth = config.seam_weight > 0 && nc > 1;
  std::vector<float> scores(smooth ? nt * nc : 0, -1.0f);
  const std::size_t seen_count = pool.Reduce(
      0, static_cast<std::int64_t>(nt), 2048, std::size_t{0},
      [&](std::int64_t b, std::int64_t e, std::size_t count) {
        for (auto t = static_cast<std::size_t>(b); t < static_cast<std::size_t>(e); ++t) {
          const Triangle& tri = mesh.triangles[t];
          const Eigen::Vector3f& a = mesh.positions[tri[0]];
          const Eigen::Vector3f ab = mesh.positions[tri[1]] - a, ac = mesh.positions[tri[2]] - a;
          const Eigen::Vector3f fn = ab.cross(ac).normalized();
          const Eigen::Vector3f centroid = a + (ab + ac) / 3.0f;
          float best = -1, best_fallback = -1;
          std::size_t pick = 0, pick_fallback = 0;
          for (std::size_t k = 0; k < nc; ++k) {
            const std::uint8_t s0 = seen[tri[0] * nc + k], s1 = seen[tri[1] * nc + k],
                               s2 = seen[tri[2] * nc + k];
            if (s0 == 0 || s1 == 0 || s2 == 0) continue;
            const Eigen::Vector3f ray = prep[k].centre - centroid;
            const float d2 = std::max(ray.squaredNorm(), 1e-12f);
            const float cos = std::max(fn.dot(ray) / std::sqrt(d2), 0.0f);
            const float score = std::pow(cos, config.angle_power) / d2;
            if (s0 == 1 && s1 == 1 && s2 == 1) {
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
  if (smooth) SmoothViewChoice(mesh, scores, nc, config.seam_weight, choice);
  return seen_count;
}

void SmoothViewChoice(const TriangleMesh& mesh, std::span<const float> scores, std::size_t nc,
                      float seam_weight, std::vector<std::uint8_t>& choice) {
  // A Potts labelling (Lempitsky & Ivanov 2007; Waechter et al. 2014 solve it by graph cuts) by
  // iterated conditional modes: each triangle seen whole by two or more views takes the view that
  // minimizes (1 - score / best score) + seam_weight * (the fraction of the triangles sharing its
  // corners that use another view). Three sweeps; triangles only one view sees keep it.
  const std::size_t nv = mesh.positions.size(), nt = mesh.triangles.size();
  std::vector<std::uint32_t> start(nv + 1, 0), around;
  for (const Triangle& tri : mesh.triangles)
    for (const std::uint32_t v : tri) ++start[v + 1];
  for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
  around.resize(start[nv]);
  std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
  for (std::size_t t = 0; t < nt; ++t)
    for (const std::uint32_t v : mesh.triangles[t])
      around[fill[v]++] = static_cast<std::uint32_t>(t);
  std::vector<std::uint32_t> open;  // triangles with a choice to make
  for (std::size_t t = 0; t < nt; ++t) {
    int views = 0;
    for (std::size_t k = 0; k < nc; ++k) views += scores[t * nc + k] > 0;
    if (views >= 2) open.push_back(static_cast<std::uint32_t>(t));
  }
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

Eigen::Vector2f ViewUv(const UvCamera& camera, std::size_t index, const TileLayout& layout,
                       const Eigen::Vector3f& p_world) {
  const PinholeIntrinsics& k = camera.color_camera.intrinsics;
  const Eigen::Vector3d pc = camera.T_world_color.Inverse() * p_world.cast<double>();
  // Seed 002 Algorithm 1: u = x f / z + c (here through the lens distortion), then over the size.
  Eigen::Vector2d px(0, 0);
  if (pc.z() > 1e-9) px = camera.color_camera.Project(pc);
  px.x() = std::clamp(px.x(), 0.0, static_cast<double>(k.width - 1));
  px.y() = std::clamp(px.y(), 0.0, static_cast<double>(k.height - 1));
  const int col = static_cast<int>(index) % std::max(layout.columns, 1);
  const int row = static_cast<int>(index) / std::max(layout.columns, 1);
  const double x = col * layout.tile_width + px.x() + 0.5;
  const double y = row * layout.tile_height + px.y() + 0.5;
  return {static_cast<float>(x / layout.width()), static_cast<float>(y / layout.height())};
}

Status ComputeReceiverUvs(TriangleMesh& mesh, std::span<const UvCamera> cameras) {
  if (mesh.source_camera.size() != mesh.positions.size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("receiver UVs: source_camera has {} entries for {} vertices",
                                 mesh.source_camera.size(), mesh.positions.size()));
  }
  std::vector<PinholeIntrinsics> sizes;
  for (const UvCamera& c : cameras) sizes.push_back(c.color_camera.intrinsics);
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
    mesh.uvs[i] = ViewUv(cameras[c], c, layout, mesh.positions[i]);
  }
  return {};
}

ViewTextureStats TextureFromViews(TriangleMesh& mesh, std::span<const ColorView> views,
                                  const TileLayout& layout_in, const VertexColorConfig& config,
                                  const Parallel& pool, ColorImage& texture) {
  ViewTextureStats stats;
  if (mesh.normals.size() != mesh.positions.size()) mesh.ComputeVertexNormals();
  const std::size_t nv = mesh.positions.size(), nt = mesh.triangles.size(), nc = views.size();
  if (nc == 0 || nv == 0) return stats;
  std::size_t max_index = 0;
  for (std::size_t k = 0; k < nc; ++k) max_index = std::max(max_index, CameraIndex(views[k], k));
  TileLayout layout = layout_in;
  if (layout.columns == 0 && nc > 0) {
    std::vector<PinholeIntrinsics> sizes(max_index + 1);
    for (std::size_t k = 0; k < nc; ++k) {
      sizes[CameraIndex(views[k], k)] = views[k].color_camera->intrinsics;
    }
    layout = MakeTileLayout(sizes);
  }
  std::vector<detail::PreparedView> prep;
  detail::PrepareViews(views, prep);

  std::vector<std::uint8_t> choice;
  stats.triangles_seen = detail::ChooseViews(mesh, views, prep, config, pool, choice);

  // One output vertex per (vertex, camera) pair that some triangle uses.
  std::vector<std::int32_t> remap(nv * std::max<std::size_t>(nc, 1), -1);
  std::vector<std::uint32_t> origin;
  origin.reserve(nv + nv / 4);
  std::vector<std::uint8_t> origin_view;
  origin_view.reserve(nv + nv / 4);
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
  stats.vertices_added = origin.size() > nv ? origin.size() - nv : 0;
  std::vector<Eigen::Vector3f> positions(origin.size()), normals(origin.size());
  mesh.uvs.resize(origin.size());
  mesh.source_camera.resize(origin.size());
  std::vector<UvCamera> cams(nc);
  for (std::size_t k = 0; k < nc; ++k) cams[k] = {*views[k].color_camera, views[k].T_world_color};
  for (std::size_t i = 0; i < origin.size(); ++i) {
    positions[i] = mesh.positions[origin[i]];
    normals[i] = mesh.normals[origin[i]];
    const std::size_t k = origin_view[i];
    const std::size_t index = CameraIndex(views[k], k);
    mesh.source_camera[i] = static_cast<std::uint8_t>(index);
    mesh.uvs[i] = ViewUv(cams[k], index, layout, positions[i]);
  }
  mesh.positions = std::move(positions);
  mesh.normals = std::move(normals);
  mesh.colors.clear();

  // The tiled texture, each view's gain applied through a lookup table per channel.
  texture.Resize(layout.width(), layout.height());
  bool covered = true;  // every tile filled by an image of its full size
  std::vector<std::uint8_t> tile_used(static_cast<std::size_t>(layout.columns * layout.rows), 0);
  for (std::size_t k = 0; k < nc; ++k) {
    const std::size_t index = CameraIndex(views[k], k);
    if (index < tile_used.size()) tile_used[index] = 1;
    covered = covered && views[k].color->width() == layout.tile_width &&
              views[k].color->height() == layout.tile_height;
  }
  for (std::uint8_t u : tile_used) covered = covered && u;
  if (!covered) texture.Fill({0, 0, 0});
  for (std::size_t k = 0; k < nc; ++k) {
    const ColorView& v = views[k];
    std::uint8_t lut[3][256];
    for (int c = 0; c < 3; ++c)
      for (int x = 0; x < 256; ++x) {
        lut[c][x] = static_cast<std::uint8_t>(
            std::lround(std::clamp(static_cast<float>(x) * v.gain[c], 0.0f, 255.0f)));
      }
    const int index = static_cast<int>(CameraIndex(v, k));
    const int x0 = (index % layout.columns) * layout.tile_width;
    const int y0 = (index / layout.columns) * layout.tile_height;
    const ColorImage& src = *v.color;
    const int w = std::min(src.width(), layout.tile_width);
    const int h = std::min(src.height(), layout.tile_height);
    pool.For(0, h, 64, [&](std::int64_t b, std::int64_t e) {
      for (auto y = static_cast<int>(b); y < static_cast<int>(e); ++y) {
        const Rgb8* in = src.Row(y).data();
        Rgb8* out = texture.Row(y0 + y).data() + x0;
        for (int x = 0; x < w; ++x) out[x] = {lut[0][in[x].r], lut[1][in[x].g], lut[2][in[x].b]};
      }
    });
  }
  return stats;
}

}  // namespace telemesh::texture
