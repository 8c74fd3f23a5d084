#include "telemesh/eval/visibility.hpp"

#include <cmath>

namespace telemesh::eval {

TriangleMesh VisibleSubmesh(const TriangleMesh& mesh, std::span<const ReferenceView> views,
                            float tolerance_m) {
  TriangleMesh out;
  out.positions = mesh.positions;
  for (const Triangle& t : mesh.triangles) {
    const Eigen::Vector3d c =
        ((mesh.positions[t[0]] + mesh.positions[t[1]] + mesh.positions[t[2]]) / 3.0f)
            .cast<double>();
    for (const ReferenceView& v : views) {
      const Eigen::Vector3d p = v.T_world_cam.Inverse() * c;
      if (p.z() <= 0) continue;
      const Eigen::Vector2d px = v.camera->Project(p);
      const auto x = static_cast<int>(std::lround(px.x()));
      const auto y = static_cast<int>(std::lround(px.y()));
      if (!v.depth->Contains(x, y)) continue;
      if (v.labels != nullptr && (*v.labels)(x, y) != v.label) continue;
      const float d = (*v.depth)(x, y);
      if (d > 0 && std::abs(d - static_cast<float>(p.z())) < tolerance_m) {
        out.triangles.push_back(t);
        break;
      }
    }
  }
  return out;
}

}  // namespace telemesh::eval
