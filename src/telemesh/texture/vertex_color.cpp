#include "telemesh/texture/vertex_color.hpp"

#include <algorithm>
#include <cmath>

#include "telemesh/texture/sampling.hpp"

namespace telemesh::texture {
namespace detail {

void PrepareViews(std::span<const ColorView> views, std::vector<PreparedView>& out) {
  out.clear();
  out.reserve(views.size());
  for (const ColorView& v : views) {
    out.push_back({v.T_world_color.Inverse().cast<float>(), v.T_world_depth.Inverse().cast<float>(),
                   v.T_world_color.t.cast<float>(), PinholeF::From(v.depth_intrinsics)});
  }
}

ViewSample SampleView(const ColorView& v, const PreparedView& pr, const Eigen::Vector3f& p,
                      const Eigen::Vector3f& n, const VertexColorConfig& config) {
  ViewSample s;
  const Eigen::Vector3f to_cam = pr.centre - p;
  const float dist = to_cam.norm();
  const float cos = n.dot(to_cam) / std::max(dist, 1e-6f);
  const Eigen::Vector3f pc = pr.T_color_world * p;
  if (pc.z() <= 0) return s;
  s.pixel = v.color_camera->Project(pc.cast<double>());
  if (!v.color_camera->InImage(s.pixel)) return s;
  s.in_image = true;
  const float c = std::max(cos, 0.0f);
  const float shade = config.angle_power == 2.0f ? c * c : std::pow(c, config.angle_power);
  s.weight = shade / std::max(dist * dist, 1e-12f);
  if (cos < config.min_cos) return s;
  if (v.depth != nullptr) {  // visibility: the depth camera must measure this point
    const Eigen::Vector3f pd = pr.T_depth_world * p;
    if (pd.z() <= 0) return s;
    const Eigen::Vector2f q = pr.depth_k.Project(pd);
    const int x = static_cast<int>(std::lround(q.x())), y = static_cast<int>(std::lround(q.y()));
    if (!v.depth->raw.Contains(x, y)) return s;
    const float d = v.depth->MetresAt(x, y);
    if (d <= 0 || std::abs(d - pd.z()) > config.depth_tolerance_m) return s;
  }
  s.visible = true;
  return s;
}

bool BlendColor(std::span<const ColorView> views, std::span<const PreparedView> prep,
                const Eigen::Vector3f& p, const Eigen::Vector3f& n, const VertexColorConfig& config,
                Eigen::Vector3f& rgb) {
  Eigen::Vector3f sum = Eigen::Vector3f::Zero(), fallback = Eigen::Vector3f::Zero();
  float wsum = 0, fallback_w = 0;
  for (std::size_t k = 0; k < views.size(); ++k) {
    const ColorView& v = views[k];
    const ViewSample s = SampleView(v, prep[k], p, n, config);
    if (!s.in_image) continue;
    const Eigen::Vector3f c =
        SampleBilinear(*v.color, static_cast<float>(s.pixel.x()), static_cast<float>(s.pixel.y()))
            .cwiseProduct(v.gain);
    fallback += (s.weight + 1e-6f) * c;
    fallback_w += s.weight + 1e-6f;
    if (!s.visible) continue;
    sum += s.weight * c;
    wsum += s.weight;
  }
  if (wsum > 0) {
    rgb = sum / wsum;
    return true;
  }
  rgb = fallback_w > 0 ? Eigen::Vector3f(fallback / fallback_w) : Eigen::Vector3f(128, 128, 128);
  return false;
}

}  // namespace detail

std::size_t ColorVertices(TriangleMesh& mesh, std::span<const ColorView> views,
                          const VertexColorConfig& config, const Parallel& pool) {
  if (mesh.normals.size() != mesh.positions.size()) mesh.ComputeVertexNormals();
  mesh.colors.resize(mesh.positions.size());
  std::vector<detail::PreparedView> prep;
  detail::PrepareViews(views, prep);
  return pool.Reduce(
      0, static_cast<std::int64_t>(mesh.positions.size()), 2048, std::size_t{0},
      [&](std::int64_t b, std::int64_t e, std::size_t seen) {
        for (std::int64_t i = b; i < e; ++i) {
          const auto vi = static_cast<std::size_t>(i);
          Eigen::Vector3f c;
          if (detail::BlendColor(views, prep, mesh.positions[vi], mesh.normals[vi], config, c)) {
            ++seen;
          }
          mesh.colors[vi] = detail::ToRgb8(c);
        }
        return seen;
      },
      [](std::size_t a, std::size_t b) { return a + b; });
}

}  // namespace telemesh::texture
