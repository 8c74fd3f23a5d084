#include "telemesh/texture/render.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "telemesh/texture/sampling.hpp"

namespace telemesh::texture {

void RenderMesh(const TriangleMesh& mesh, const ColorImage* texture, const PinholeIntrinsics& k,
                const Transform3d& T_world_cam, ColorImage& color, MaskImage& covered) {
  const int w = k.width, h = k.height;
  color.Resize(w, h);
  color.Fill({0, 0, 0});
  covered.Resize(w, h);
  covered.Fill(0);
  std::vector<float> zbuf(static_cast<std::size_t>(w) * static_cast<std::size_t>(h),
                          std::numeric_limits<float>::max());
  const bool textured =
      texture != nullptr && !texture->empty() && mesh.uvs.size() == mesh.positions.size();
  const bool colored = mesh.colors.size() == mesh.positions.size();
  const Transform3f T_cam_world = T_world_cam.Inverse().cast<float>();
  const PinholeF pk = PinholeF::From(k);
  const float tw = textured ? static_cast<float>(texture->width()) : 0;
  const float th = textured ? static_cast<float>(texture->height()) : 0;
  for (const Triangle& tri : mesh.triangles) {
    Eigen::Vector3f pc[3];
    Eigen::Vector2f q[3];
    bool behind = false;
    for (int i = 0; i < 3; ++i) {
      pc[i] = T_cam_world * mesh.positions[tri[static_cast<std::size_t>(i)]];
      if (pc[i].z() < 0.05f) behind = true;
      q[i] = pk.Project(pc[i]);
    }
    if (behind) continue;
    const float area =
        (q[1] - q[0]).x() * (q[2] - q[0]).y() - (q[1] - q[0]).y() * (q[2] - q[0]).x();
    if (std::abs(area) < 1e-12f) continue;
    const int x0 =
        std::max(0, static_cast<int>(std::ceil(std::min({q[0].x(), q[1].x(), q[2].x()}))));
    const int x1 =
        std::min(w - 1, static_cast<int>(std::floor(std::max({q[0].x(), q[1].x(), q[2].x()}))));
    const int y0 =
        std::max(0, static_cast<int>(std::ceil(std::min({q[0].y(), q[1].y(), q[2].y()}))));
    const int y1 =
        std::min(h - 1, static_cast<int>(std::floor(std::max({q[0].y(), q[1].y(), q[2].y()}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2f p(static_cast<float>(x), static_cast<float>(y));
        const auto edge = [&](int a, int b) {
          return ((q[b] - q[a]).x() * (p - q[a]).y() - (q[b] - q[a]).y() * (p - q[a]).x()) / area;
        };
        const float b0 = edge(1, 2), b1 = edge(2, 0), b2 = edge(0, 1);
        if (b0 < 0 || b1 < 0 || b2 < 0) continue;
        // Perspective-correct weights: screen barycentrics over depth, renormalized.
        const float i0 = b0 / pc[0].z(), i1 = b1 / pc[1].z(), i2 = b2 / pc[2].z();
        const float isum = i0 + i1 + i2;
        const float z = 1.0f / isum;
        const std::size_t idx =
            static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x);
        if (z >= zbuf[idx]) continue;
        zbuf[idx] = z;
        const float c0 = i0 * z, c1 = i1 * z, c2 = i2 * z;
        Eigen::Vector3f rgb(128, 128, 128);
        if (textured) {
          const Eigen::Vector2f uv =
              c0 * mesh.uvs[tri[0]] + c1 * mesh.uvs[tri[1]] + c2 * mesh.uvs[tri[2]];
          rgb = SampleBilinear(*texture, uv.x() * tw - 0.5f, uv.y() * th - 0.5f);
        } else if (colored) {
          const auto f = [&](std::uint32_t v) {
            const Rgb8 c = mesh.colors[v];
            return Eigen::Vector3f(c.r, c.g, c.b);
          };
          rgb = c0 * f(tri[0]) + c1 * f(tri[1]) + c2 * f(tri[2]);
        }
        color(x, y) = detail::ToRgb8(rgb);
        covered(x, y) = 255;
      }
  }
}

}  // namespace telemesh::texture
