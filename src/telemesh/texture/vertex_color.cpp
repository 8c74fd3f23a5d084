#include "telemesh/texture/vertex_color.hpp"

#include <algorithm>
#include <cmath>

namespace telemesh::texture {
namespace {

// Bilinear sample of an RGB image at (u, v) with pixel centres at integers. Precondition: inside.
Eigen::Vector3f Sample(const ColorImage& img, float u, float v) {
  const int x0 = std::clamp(static_cast<int>(std::floor(u)), 0, img.width() - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(v)), 0, img.height() - 1);
  const int x1 = std::min(x0 + 1, img.width() - 1), y1 = std::min(y0 + 1, img.height() - 1);
  const float ax = std::clamp(u - static_cast<float>(x0), 0.0f, 1.0f);
  const float ay = std::clamp(v - static_cast<float>(y0), 0.0f, 1.0f);
  const auto c = [&](int x, int y) {
    const Rgb8 p = img(x, y);
    return Eigen::Vector3f(p.r, p.g, p.b);
  };
  return (1 - ay) * ((1 - ax) * c(x0, y0) + ax * c(x1, y0)) +
         ay * ((1 - ax) * c(x0, y1) + ax * c(x1, y1));
}

}  // namespace

std::size_t ColorVertices(TriangleMesh& mesh, std::span<const ColorView> views,
                          const VertexColorConfig& config, const Parallel& pool) {
  if (mesh.normals.size() != mesh.positions.size()) mesh.ComputeVertexNormals();
  mesh.colors.resize(mesh.positions.size());
  struct Prepared {
    Transform3f T_color_world, T_depth_world;
    Eigen::Vector3f centre;  // colour camera centre in the world
    PinholeF depth_k;
  };
  std::vector<Prepared> prep;
  prep.reserve(views.size());
  for (const ColorView& v : views) {
    prep.push_back({v.T_world_color.Inverse().cast<float>(), v.T_world_depth.Inverse().cast<float>(),
                    v.T_world_color.t.cast<float>(), PinholeF::From(v.depth_intrinsics)});
  }
  return pool.Reduce(
      0, static_cast<std::int64_t>(mesh.positions.size()), 2048, std::size_t{0},
      [&](std::int64_t b, std::int64_t e, std::size_t seen) {
        for (std::int64_t i = b; i < e; ++i) {
          const auto vi = static_cast<std::size_t>(i);
          const Eigen::Vector3f& p = mesh.positions[vi];
          const Eigen::Vector3f& n = mesh.normals[vi];
          Eigen::Vector3f sum = Eigen::Vector3f::Zero(), fallback = Eigen::Vector3f::Zero();
          float wsum = 0, fallback_w = 0;
          for (std::size_t k = 0; k < views.size(); ++k) {
            const ColorView& v = views[k];
            const Prepared& pr = prep[k];
            const Eigen::Vector3f to_cam = pr.centre - p;
            const float dist = to_cam.norm();
            const float cos = n.dot(to_cam) / std::max(dist, 1e-6f);
            const Eigen::Vector3f pc = pr.T_color_world * p;
            if (pc.z() <= 0) continue;
            const Eigen::Vector2d px = v.color_camera->Project(pc.cast<double>());
            if (!v.color_camera->InImage(px)) continue;
            const Eigen::Vector3f rgb =
                Sample(*v.color, static_cast<float>(px.x()), static_cast<float>(px.y()));
            const float w = std::pow(std::max(cos, 0.0f), config.angle_power) / (dist * dist);
            fallback += (w + 1e-6f) * rgb;
            fallback_w += w + 1e-6f;
            if (cos < config.min_cos) continue;
            if (v.depth != nullptr) {  // visibility: the depth camera must measure this point
              const Eigen::Vector3f pd = pr.T_depth_world * p;
              if (pd.z() <= 0) continue;
              const Eigen::Vector2f q = pr.depth_k.Project(pd);
              const int x = static_cast<int>(std::lround(q.x())), y = static_cast<int>(std::lround(q.y()));
              if (!v.depth->raw.Contains(x, y)) continue;
              const float d = v.depth->MetresAt(x, y);
              if (d <= 0 || std::abs(d - pd.z()) > config.depth_tolerance_m) continue;
            }
            sum += w * rgb;
            wsum += w;
          }
          Eigen::Vector3f c(128, 128, 128);
          if (wsum > 0) {
            c = sum / wsum;
            ++seen;
          } else if (fallback_w > 0) {
            c = fallback / fallback_w;
          }
          mesh.colors[vi] = {static_cast<std::uint8_t>(std::lround(std::clamp(c.x(), 0.0f, 255.0f))),
                             static_cast<std::uint8_t>(std::lround(std::clamp(c.y(), 0.0f, 255.0f))),
                             static_cast<std::uint8_t>(std::lround(std::clamp(c.z(), 0.0f, 255.0f)))};
        }
        return seen;
      },
      [](std::size_t a, std::size_t b) { return a + b; });
}

}  // namespace telemesh::texture
