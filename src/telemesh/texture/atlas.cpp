#include "telemesh/texture/atlas.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include <fmt/format.h>

#include "telemesh/texture/sampling.hpp"

namespace telemesh::texture {
namespace {

// Layout of one cell of side s (texel units, texel i spans [i, i + 1]): patch A has its right angle
// at (g, g) and its long side on x + y = s - c; patch B mirrors it about the cell's centre. Texel
// centres with x + y < s belong to A, the rest to B. A bilinear tap reads texel centres less than
// one texel away on each axis, i.e. less than 2 away in x + y, so c = 2g keeps A's taps on A's
// texels for the first mip levels, as the gutter g does on the outer sides.
struct CellGeometry {
  float s, g, c;
  std::array<Eigen::Vector2f, 3> Patch(int which) const {
    const float leg_end = s - c - g;
    if (which == 0) return {{{g, g}, {leg_end, g}, {g, leg_end}}};
    return {{{s - g, s - g}, {s - leg_end, s - g}, {s - g, s - leg_end}}};
  }
};

// Barycentric coordinates of q in triangle (a, b, c), clamped onto the triangle: gutter texels take
// a point of their own triangle.
Eigen::Vector3f ClampedBarycentric(const std::array<Eigen::Vector2f, 3>& t,
                                   const Eigen::Vector2f& q) {
  const Eigen::Vector2f e1 = t[1] - t[0], e2 = t[2] - t[0], d = q - t[0];
  const float det = e1.x() * e2.y() - e1.y() * e2.x();
  const float b1 = (d.x() * e2.y() - d.y() * e2.x()) / det;
  const float b2 = (e1.x() * d.y() - e1.y() * d.x()) / det;
  Eigen::Vector3f b(1 - b1 - b2, b1, b2);
  if ((b.array() >= 0).all()) return b;
  b = b.cwiseMax(0.0f);
  const float sum = b.sum();
  return sum > 0 ? Eigen::Vector3f(b / sum) : Eigen::Vector3f(1, 0, 0);
}

// One view of one triangle: its corners' projections and weights. A texel interpolates these
// instead of projecting its own point: over a 1 cm triangle 2 m away the projection is affine to
// far below a pixel, and this halves the bake's time.
struct CornerView {
  bool usable = false;    // every corner in front of the colour and depth cameras
  Eigen::Vector2f px[3];  // in the colour image (through its lens)
  Eigen::Vector2f q[3];   // in the (undistorted) depth image
  float z[3];             // depth-camera z
  float cos[3], w[3];     // as SampleView: cos to the ray, cos^power / dist^2
};

void PrepareCorners(const ColorView& v, const detail::PreparedView& pr,
                    const std::array<Eigen::Vector3f, 3>& p,
                    const std::array<Eigen::Vector3f, 3>& n, const VertexColorConfig& config,
                    CornerView& out) {
  out.usable = false;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3f pc = pr.T_color_world * p[static_cast<std::size_t>(i)];
    if (pc.z() <= 0) return;
    out.px[i] = v.color_camera->Project(pc.cast<double>()).cast<float>();
    const Eigen::Vector3f pd = pr.T_depth_world * p[static_cast<std::size_t>(i)];
    if (v.depth != nullptr && pd.z() <= 0) return;
    out.q[i] = v.depth != nullptr ? pr.depth_k.Project(pd) : Eigen::Vector2f::Zero();
    out.z[i] = pd.z();
    const Eigen::Vector3f to_cam = pr.centre - p[static_cast<std::size_t>(i)];
    const float dist = to_cam.norm();
    const float c = n[static_cast<std::size_t>(i)].dot(to_cam) / std::max(dist, 1e-6f);
    const float cp = std::max(c, 0.0f);
    out.cos[i] = c;
    out.w[i] = (config.angle_power == 2.0f ? cp * cp : std::pow(cp, config.angle_power)) /
               std::max(dist * dist, 1e-12f);
  }
  out.usable = true;
}

// BlendColor (sampling.hpp) with the corners' projections interpolated at barycentric b.
bool BlendAt(std::span<const ColorView> views, std::span<const CornerView> corners,
             const Eigen::Vector3f& b, const VertexColorConfig& config, Eigen::Vector3f& rgb) {
  Eigen::Vector3f sum = Eigen::Vector3f::Zero(), fallback = Eigen::Vector3f::Zero();
  float wsum = 0, fallback_w = 0;
  for (std::size_t k = 0; k < views.size(); ++k) {
    const CornerView& cv = corners[k];
    if (!cv.usable) continue;
    const ColorView& v = views[k];
    const Eigen::Vector2f px = b[0] * cv.px[0] + b[1] * cv.px[1] + b[2] * cv.px[2];
    const PinholeIntrinsics& ci = v.color_camera->intrinsics;
    if (!(px.x() >= -0.5f && px.y() >= -0.5f && px.x() < static_cast<float>(ci.width) - 0.5f &&
          px.y() < static_cast<float>(ci.height) - 0.5f)) {
      continue;
    }
    const float w = b[0] * cv.w[0] + b[1] * cv.w[1] + b[2] * cv.w[2];
    const Eigen::Vector3f c = SampleBilinear(*v.color, px.x(), px.y()).cwiseProduct(v.gain);
    fallback += (w + 1e-6f) * c;
    fallback_w += w + 1e-6f;
    if (b[0] * cv.cos[0] + b[1] * cv.cos[1] + b[2] * cv.cos[2] < config.min_cos) continue;
    if (v.depth != nullptr) {
      const Eigen::Vector2f q = b[0] * cv.q[0] + b[1] * cv.q[1] + b[2] * cv.q[2];
      const int x = static_cast<int>(std::lround(q.x())), y = static_cast<int>(std::lround(q.y()));
      if (!v.depth->raw.Contains(x, y)) continue;
      const float d = v.depth->MetresAt(x, y);
      const float z = b[0] * cv.z[0] + b[1] * cv.z[1] + b[2] * cv.z[2];
      if (d <= 0 || std::abs(d - z) > config.depth_tolerance_m) continue;
    }
    sum += w * c;
    wsum += w;
  }
  if (wsum > 0) {
    rgb = sum / wsum;
    return true;
  }
  rgb = fallback_w > 0 ? Eigen::Vector3f(fallback / fallback_w) : Eigen::Vector3f(128, 128, 128);
  return false;
}

}  // namespace

int MinAtlasCell(int gutter_px) { return 4 * std::max(gutter_px, 0) + 2; }

Expected<AtlasStats> BakeAtlas(TriangleMesh& mesh, std::span<const ColorView> views,
                               const VertexColorConfig& visibility, const AtlasConfig& config,
                               const Parallel& pool, ColorImage& atlas) {
  const std::size_t nt = mesh.triangles.size();
  const std::int64_t cells = static_cast<std::int64_t>((nt + 1) / 2);
  const int size = config.size_px;
  const int g = std::max(config.gutter_px, 0);
  if (size <= 0 || size > 16384) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("atlas: size {} px is not in 1..16384", size));
  }
  int cell =
      cells > 0 ? static_cast<int>(size / std::ceil(std::sqrt(static_cast<double>(cells)))) : size;
  while (cell > 0 && static_cast<std::int64_t>(size / cell) * (size / cell) < cells) --cell;
  if (cell < MinAtlasCell(g)) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("atlas: {} triangles do not fit a {} px atlas with a gutter of {} "
                                 "px (cells of {} px, at least {} needed); raise --atlas-size",
                                 nt, size, g, cell, MinAtlasCell(g)));
  }
  if (mesh.normals.size() != mesh.positions.size()) mesh.ComputeVertexNormals();
  const int columns = size / cell;
  const CellGeometry geom{static_cast<float>(cell), static_cast<float>(g),
                          static_cast<float>(2 * g)};
  std::vector<detail::PreparedView> prep;
  detail::PrepareViews(views, prep);

  // Corner order per triangle: the corner opposite the longest edge goes to the right angle, so
  // the longest edge lies on the patch's long side.
  std::vector<std::array<std::uint32_t, 3>> corners(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const Triangle& tri = mesh.triangles[t];
    int longest = 0;
    float best = -1;
    for (int i = 0; i < 3; ++i) {
      const float l = (mesh.positions[tri[static_cast<std::size_t>((i + 1) % 3)]] -
                       mesh.positions[tri[static_cast<std::size_t>((i + 2) % 3)]])
                          .squaredNorm();
      if (l > best) {
        best = l;
        longest = i;
      }
    }
    corners[t] = {tri[static_cast<std::size_t>(longest)],
                  tri[static_cast<std::size_t>((longest + 1) % 3)],
                  tri[static_cast<std::size_t>((longest + 2) % 3)]};
  }

  atlas.Resize(size, size);
  atlas.Fill({0, 0, 0});
  const std::size_t seen = pool.Reduce(
      0, cells, 16, std::size_t{0},
      [&](std::int64_t b, std::int64_t e, std::size_t count) {
        std::vector<CornerView> cvs(2 * views.size());
        for (std::int64_t ci = b; ci < e; ++ci) {
          const int ox = static_cast<int>(ci % columns) * cell;
          const int oy = static_cast<int>(ci / columns) * cell;
          for (int which = 0; which < 2; ++which) {
            const auto t = static_cast<std::size_t>(2 * ci + which);
            if (t >= nt) continue;
            const std::array<std::uint32_t, 3>& v = corners[t];
            const std::array<Eigen::Vector3f, 3> p = {mesh.positions[v[0]], mesh.positions[v[1]],
                                                      mesh.positions[v[2]]};
            const std::array<Eigen::Vector3f, 3> n = {mesh.normals[v[0]], mesh.normals[v[1]],
                                                      mesh.normals[v[2]]};
            for (std::size_t k = 0; k < views.size(); ++k) {
              PrepareCorners(views[k], prep[k], p, n, visibility,
                             cvs[static_cast<std::size_t>(which) * views.size() + k]);
            }
          }
          for (int j = 0; j < cell; ++j) {
            Rgb8* row = atlas.Row(oy + j).data() + ox;
            for (int i = 0; i < cell; ++i) {
              const int which = i + j + 1 < cell ? 0 : 1;
              const auto t = static_cast<std::size_t>(2 * ci + which);
              if (t >= nt) continue;
              const Eigen::Vector3f bc = ClampedBarycentric(
                  geom.Patch(which), {static_cast<float>(i) + 0.5f, static_cast<float>(j) + 0.5f});
              Eigen::Vector3f rgb;
              const std::span<const CornerView> mine(
                  cvs.data() + static_cast<std::size_t>(which) * views.size(), views.size());
              if (BlendAt(views, mine, bc, visibility, rgb)) ++count;
              row[i] = detail::ToRgb8(rgb);
            }
          }
        }
        return count;
      },
      [](std::size_t x, std::size_t y) { return x + y; });

  // Three vertices per triangle, uvs at the patch corners.
  std::vector<Eigen::Vector3f> positions(3 * nt), normals(3 * nt);
  mesh.uvs.resize(3 * nt);
  const float inv = 1.0f / static_cast<float>(size);
  for (std::size_t t = 0; t < nt; ++t) {
    const auto ci = static_cast<std::int64_t>(t / 2);
    const Eigen::Vector2f origin(static_cast<float>(static_cast<int>(ci % columns) * cell),
                                 static_cast<float>(static_cast<int>(ci / columns) * cell));
    const std::array<Eigen::Vector2f, 3> patch = geom.Patch(static_cast<int>(t % 2));
    for (std::size_t k = 0; k < 3; ++k) {
      const std::size_t o = 3 * t + k;
      positions[o] = mesh.positions[corners[t][k]];
      normals[o] = mesh.normals[corners[t][k]];
      mesh.uvs[o] = (origin + patch[k]) * inv;
    }
    // Keep the triangle's winding: corners[t] is a rotation of the original corner order.
    mesh.triangles[t] = {static_cast<std::uint32_t>(3 * t), static_cast<std::uint32_t>(3 * t + 1),
                         static_cast<std::uint32_t>(3 * t + 2)};
  }
  mesh.positions = std::move(positions);
  mesh.normals = std::move(normals);
  mesh.colors.clear();
  mesh.source_camera.clear();
  AtlasStats stats;
  stats.cell_px = cell;
  stats.texels_seen = seen;
  const auto c2 = static_cast<std::size_t>(cell);
  stats.texels_used = nt / 2 * c2 * c2 + nt % 2 * c2 * (c2 - 1) / 2;
  return stats;
}

}  // namespace telemesh::texture
