#include "mesh_preview.hpp"

#include <algorithm>
#include <cmath>

#include "telemesh/core/raster.hpp"

namespace telemesh::app {

ColorImage RenderMeshPreview(const TriangleMesh& mesh, const Eigen::Vector3f& up, int views,
                             int size) {
  ColorImage out(views * size, size, Rgb8{30, 30, 36});
  if (mesh.triangles.empty()) return out;
  const Aabb box = mesh.Bounds();
  const Eigen::Vector3f center = 0.5f * (box.min + box.max);
  const float radius = 0.5f * box.Size().norm();
  VisibilityBuffer vis;
  for (int view = 0; view < views; ++view) {
    // A camera orbiting the up axis: its rows are (right, down, forward) in world coordinates.
    const float angle = 2.0f * 3.14159265f * static_cast<float>(view) / static_cast<float>(views);
    const Eigen::Vector3f u = up.normalized();
    const Eigen::Vector3f any =
        std::abs(u.x()) < 0.9f ? Eigen::Vector3f::UnitX() : Eigen::Vector3f::UnitY();
    const Eigen::Vector3f side0 = u.cross(any).normalized();
    const Eigen::Vector3f forward =
        Eigen::AngleAxisf(angle, u) * side0;  // horizontal, towards the mesh
    const Eigen::Vector3f right = forward.cross(u).normalized();
    Eigen::Matrix3f R;
    R.row(0) = right;
    R.row(1) = -u;
    R.row(2) = forward;
    vis.Reset(size, size);
    const float scale = 0.95f * static_cast<float>(size) / (2.0f * radius);
    // A headlight a little above and left of each view (camera coordinates), lighting both faces
    // alike.
    const Eigen::Vector3f light = Eigen::Vector3f(-0.3f, -0.4f, -1.0f).normalized();
    auto to_screen = [&](const Eigen::Vector3f& p) {
      const Eigen::Vector3f q = R * (p - center);  // view looks along +z
      return Eigen::Vector3f(q.x() * scale + 0.5f * static_cast<float>(size),
                             q.y() * scale + 0.5f * static_cast<float>(size), q.z());
    };
    VisibilityTarget target = vis.target();
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      const Triangle& tri = mesh.triangles[t];
      ScreenVertex s[3];
      for (int k = 0; k < 3; ++k) {
        // Pixel centres at x + 0.5; 3 r - depth is affine on screen (orthographic), positive and
        // larger nearer, as the rasterizer's 1/z.
        const Eigen::Vector3f q = to_screen(mesh.positions[tri[static_cast<std::size_t>(k)]]);
        s[k] = {q.x() - 0.5, q.y() - 0.5, 3.0 * radius - q.z()};
      }
      RasterTriangle(s[0], s[1], s[2], static_cast<std::uint32_t>(t), 0, size, target);
    }
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const std::uint32_t id = vis.id(x, y);
        if (id == kNoTriangle) continue;
        const Triangle& t = mesh.triangles[id];
        const Eigen::Vector3f n_world = (mesh.positions[t[1]] - mesh.positions[t[0]])
                                            .cross(mesh.positions[t[2]] - mesh.positions[t[0]])
                                            .normalized();
        const float shade = 0.2f + 0.8f * std::abs((R * n_world).dot(light));
        Rgb8 base{200, 190, 175};
        if (!mesh.colors.empty()) base = mesh.colors[t[0]];
        out(view * size + x, y) = {static_cast<std::uint8_t>(static_cast<float>(base.r) * shade),
                                   static_cast<std::uint8_t>(static_cast<float>(base.g) * shade),
                                   static_cast<std::uint8_t>(static_cast<float>(base.b) * shade)};
      }
    }
  }
  return out;
}

}  // namespace telemesh::app
