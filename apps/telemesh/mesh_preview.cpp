#include "mesh_preview.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace telemesh::app {

ColorImage RenderMeshPreview(const TriangleMesh& mesh, const Eigen::Vector3f& up, int views,
                             int size) {
  ColorImage out(views * size, size, Rgb8{30, 30, 36});
  if (mesh.triangles.empty()) return out;
  const Aabb box = mesh.Bounds();
  const Eigen::Vector3f center = 0.5f * (box.min + box.max);
  const float radius = 0.5f * box.Size().norm();
  std::vector<float> zbuf(static_cast<std::size_t>(size) * static_cast<std::size_t>(size));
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
    std::fill(zbuf.begin(), zbuf.end(), std::numeric_limits<float>::max());
    const float scale = 0.95f * static_cast<float>(size) / (2.0f * radius);
    // A headlight a little above and left of each view (camera coordinates), lighting both faces
    // alike.
    const Eigen::Vector3f light = Eigen::Vector3f(-0.3f, -0.4f, -1.0f).normalized();
    auto to_screen = [&](const Eigen::Vector3f& p) {
      const Eigen::Vector3f q = R * (p - center);  // view looks along +z
      return Eigen::Vector3f(q.x() * scale + 0.5f * static_cast<float>(size),
                             q.y() * scale + 0.5f * static_cast<float>(size), q.z());
    };
    for (const Triangle& t : mesh.triangles) {
      const Eigen::Vector3f a = to_screen(mesh.positions[t[0]]);
      const Eigen::Vector3f b = to_screen(mesh.positions[t[1]]);
      const Eigen::Vector3f c = to_screen(mesh.positions[t[2]]);
      const Eigen::Vector3f n_world = (mesh.positions[t[1]] - mesh.positions[t[0]])
                                          .cross(mesh.positions[t[2]] - mesh.positions[t[0]])
                                          .normalized();
      const Eigen::Vector3f n = R * n_world;
      const float shade = 0.2f + 0.8f * std::abs(n.dot(light));
      Rgb8 base{200, 190, 175};
      if (!mesh.colors.empty()) base = mesh.colors[t[0]];
      const Rgb8 color{static_cast<std::uint8_t>(static_cast<float>(base.r) * shade),
                       static_cast<std::uint8_t>(static_cast<float>(base.g) * shade),
                       static_cast<std::uint8_t>(static_cast<float>(base.b) * shade)};
      const float area = (b.x() - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (b.y() - a.y());
      if (std::abs(area) < 1e-12f) continue;
      const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
      const int x1 =
          std::min(size - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
      const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
      const int y1 =
          std::min(size - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
      for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
          const float px = static_cast<float>(x) + 0.5f, py = static_cast<float>(y) + 0.5f;
          const float w0 = ((b.x() - px) * (c.y() - py) - (c.x() - px) * (b.y() - py)) / area;
          const float w1 = ((c.x() - px) * (a.y() - py) - (a.x() - px) * (c.y() - py)) / area;
          const float w2 = 1.0f - w0 - w1;
          if (w0 < 0 || w1 < 0 || w2 < 0) continue;
          const float z = w0 * a.z() + w1 * b.z() + w2 * c.z();
          float& zb = zbuf[static_cast<std::size_t>(y) * static_cast<std::size_t>(size) +
                           static_cast<std::size_t>(x)];
          if (z >= zb) continue;
          zb = z;
          out(view * size + x, y) = color;
        }
      }
    }
  }
  return out;
}

}  // namespace telemesh::app
