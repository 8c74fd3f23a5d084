#include "telemesh/core/geometry.hpp"

#include <fmt/format.h>

namespace telemesh {
namespace {

template <typename V>
Status CheckAttribute(const char* name, const V& attr, std::size_t n) {
  if (!attr.empty() && attr.size() != n) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("attribute {} has {} entries for {} vertices", name, attr.size(), n));
  }
  return {};
}

Status CheckFinite(const std::vector<Eigen::Vector3f>& positions) {
  for (std::size_t i = 0; i < positions.size(); ++i) {
    if (!positions[i].allFinite()) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("position {} is not finite", i));
    }
  }
  return {};
}

Aabb BoundsOf(const std::vector<Eigen::Vector3f>& positions) {
  Aabb box;
  for (const auto& p : positions) box.Extend(p);
  return box;
}

void TransformInPlace(const Transform3f& T, std::vector<Eigen::Vector3f>& positions,
                      std::vector<Eigen::Vector3f>& normals) {
  for (auto& p : positions) p = T * p;
  for (auto& n : normals) n = T.Rotate(n);
}

}  // namespace

void PointCloud::Clear() {
  positions.clear();
  normals.clear();
  colors.clear();
  labels.clear();
}

void PointCloud::Reserve(std::size_t n, bool with_normals, bool with_colors) {
  positions.reserve(n);
  if (with_normals) normals.reserve(n);
  if (with_colors) colors.reserve(n);
}

Status PointCloud::Validate() const {
  const std::size_t n = positions.size();
  TELEMESH_RETURN_IF_ERROR(CheckAttribute("normals", normals, n));
  TELEMESH_RETURN_IF_ERROR(CheckAttribute("colors", colors, n));
  TELEMESH_RETURN_IF_ERROR(CheckAttribute("labels", labels, n));
  return CheckFinite(positions);
}

Aabb PointCloud::Bounds() const { return BoundsOf(positions); }
void PointCloud::Transform(const Transform3f& T_a_b) {
  TransformInPlace(T_a_b, positions, normals);
}

void TriangleMesh::Clear() {
  positions.clear();
  normals.clear();
  colors.clear();
  uvs.clear();
  source_camera.clear();
  triangles.clear();
}

Status TriangleMesh::Validate() const {
  const std::size_t n = positions.size();
  TELEMESH_RETURN_IF_ERROR(CheckAttribute("normals", normals, n));
  TELEMESH_RETURN_IF_ERROR(CheckAttribute("colors", colors, n));
  TELEMESH_RETURN_IF_ERROR(CheckAttribute("uvs", uvs, n));
  TELEMESH_RETURN_IF_ERROR(CheckAttribute("source_camera", source_camera, n));
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    for (std::uint32_t v : triangles[t]) {
      if (v >= n) {
        return MakeError(ErrorCode::kInvalidArgument,
                         fmt::format("triangle {} refers to vertex {} of {}", t, v, n));
      }
    }
  }
  return CheckFinite(positions);
}

Aabb TriangleMesh::Bounds() const { return BoundsOf(positions); }
void TriangleMesh::Transform(const Transform3f& T_a_b) {
  TransformInPlace(T_a_b, positions, normals);
}

void TriangleMesh::ComputeVertexNormals() {
  normals.assign(positions.size(), Eigen::Vector3f::Zero());
  for (const Triangle& t : triangles) {
    const Eigen::Vector3f& a = positions[t[0]];
    // The cross product's length is twice the area: summing it weights each face by its area.
    const Eigen::Vector3f n = (positions[t[1]] - a).cross(positions[t[2]] - a);
    for (std::uint32_t v : t) normals[v] += n;
  }
  for (auto& n : normals) {
    const float len = n.norm();
    n = len > 0 ? Eigen::Vector3f(n / len) : Eigen::Vector3f::Zero();
  }
}

double TriangleMesh::Area() const {
  double area = 0;
  for (const Triangle& t : triangles) {
    const Eigen::Vector3d a = positions[t[0]].cast<double>();
    area +=
        0.5 * (positions[t[1]].cast<double>() - a).cross(positions[t[2]].cast<double>() - a).norm();
  }
  return area;
}

}  // namespace telemesh
