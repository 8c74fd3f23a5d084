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
        for (std::int64_t ci = b; ci < e; ++ci) {
          const int ox = static_cast<int>(ci % columns) * cell,
                    oy = static_cast<int>(ci / columns) * cell;
          for (int j = 0; j < cell; ++j) {
            Rgb8* row = atlas.Row(oy + j).data() + ox;
            for (int i = 0; i < cell; ++i) {
              const int which = i + j + 1 < cell ? 0 : 1;
              const auto t = static_cast<std::size_t>(2 * ci + which);
              if (t >= nt) continue;
              const std::array<std::uint32_t, 3>& v = corners[t];
              const Eigen::Vector3f bc = ClampedBarycentric(
                  geom.Patch(which), {static_cast<float>(i) + 0.5f, static_cast<float>(j) + 0.5f});
              const Eigen::Vector3f p = bc[0] * mesh.positions[v[0]] +
                                        bc[1] * mesh.positions[v[1]] + bc[2] * mesh.positions[v[2]];
              Eigen::Vector3f n = bc[0] * mesh.normals[v[0]] + bc[1] * mesh.normals[v[1]] +
                                  bc[2] * mesh.normals[v[2]];
              n.normalize();
              Eigen::Vector3f rgb;
              if (detail::BlendColor(views, prep, p, n, visibility, rgb)) ++count;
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
