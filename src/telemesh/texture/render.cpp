#include "telemesh/texture/render.hpp"

#include <algorithm>
#include <vector>

#include "telemesh/core/raster.hpp"
#include "telemesh/texture/sampling.hpp"

namespace telemesh::texture {
namespace {

constexpr float kNear = 0.05f;  // metres

// Barycentrics (b1, b2) of the point where the ray (rx, ry, 1) from the camera centre meets the
// plane of v0 v1 v2 (Möller & Trumbore 1997 with the origin at 0): perspective-correct weights of
// the second and third corner. Clamped to the triangle, since pixels on a silhouette are drawn
// within the rasterizer's tolerance.
Eigen::Vector2f RayBarycentrics(const Eigen::Vector3f& v0, const Eigen::Vector3f& v1,
                                const Eigen::Vector3f& v2, float rx, float ry) {
  const Eigen::Vector3f d(rx, ry, 1.0f);
  const Eigen::Vector3f e1 = v1 - v0, e2 = v2 - v0;
  const Eigen::Vector3f p = d.cross(e2);
  const float det = e1.dot(p);
  if (det == 0.0f) return {1.0f / 3.0f, 1.0f / 3.0f};
  const float inv = 1.0f / det;
  const Eigen::Vector3f s = -v0;
  float b1 = std::clamp(s.dot(p) * inv, 0.0f, 1.0f);
  float b2 = std::clamp(d.dot(s.cross(e1)) * inv, 0.0f, 1.0f);
  if (b1 + b2 > 1.0f) {
    const float scale = 1.0f / (b1 + b2);
    b1 *= scale;
    b2 *= scale;
  }
  return {b1, b2};
}

}  // namespace

void RenderMesh(const TriangleMesh& mesh, const ColorImage* texture, const PinholeIntrinsics& k,
                const Transform3d& T_world_cam, ColorImage& color, MaskImage& covered) {
  const int w = k.width, h = k.height;
  color.Resize(w, h);
  color.Fill({0, 0, 0});
  covered.Resize(w, h);
  covered.Fill(0);
  const Transform3f T_cam_world = T_world_cam.Inverse().cast<float>();
  std::vector<Eigen::Vector3f> cam(mesh.positions.size());
  for (std::size_t i = 0; i < cam.size(); ++i) cam[i] = T_cam_world * mesh.positions[i];
  VisibilityBuffer vis;
  RasterizePinhole(cam, mesh.triangles, k, kNear, vis);
  const bool textured =
      texture != nullptr && !texture->empty() && mesh.uvs.size() == mesh.positions.size();
  const bool colored = mesh.colors.size() == mesh.positions.size();
  const float tw = textured ? static_cast<float>(texture->width()) : 0;
  const float th = textured ? static_cast<float>(texture->height()) : 0;
  const PinholeF pk = PinholeF::From(k);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const std::uint32_t id = vis.id(x, y);
      if (id == kNoTriangle) continue;
      const Triangle& tri = mesh.triangles[id];
      const Eigen::Vector2f b = RayBarycentrics(cam[tri[0]], cam[tri[1]], cam[tri[2]],
                                                (static_cast<float>(x) - pk.cx) / pk.fx,
                                                (static_cast<float>(y) - pk.cy) / pk.fy);
      const float c0 = 1.0f - b.x() - b.y(), c1 = b.x(), c2 = b.y();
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
