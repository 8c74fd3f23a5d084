#include "telemesh/core/geometry.hpp"

#include <algorithm>

#include <fmt/format.h>

#include "telemesh/core/mesh_normals.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh {
namespace {

// The one normal kernel: triangles [t0, t1) add their cross products (twice their area along
// their normal, so the sum weights faces by area) to `sum` at their vertices.
void SumFaceNormals(const Eigen::Vector3f* position, const Triangle* triangles, std::size_t t0,
                    std::size_t t1, Eigen::Vector3f* sum) {
  for (std::size_t i = t0; i < t1; ++i) {
    const Triangle& t = triangles[i];
    const Eigen::Vector3f& a = position[t[0]];
    const Eigen::Vector3f face = (position[t[1]] - a).cross(position[t[2]] - a);
    for (std::uint32_t v : t) sum[v] += face;
  }
}

Eigen::Vector3f UnitOrZero(const Eigen::Vector3f& sum) {
  const float len = sum.norm();
  return len > 0 ? Eigen::Vector3f(sum / len) : Eigen::Vector3f::Zero();
}

// Below this many triangles the parallel normals take the serial path (splitting costs more).
constexpr std::size_t kParallelNormalTriangles = 8192;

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
  SumFaceNormals(positions.data(), triangles.data(), 0, triangles.size(), normals.data());
  for (Eigen::Vector3f& n : normals) n = UnitOrZero(n);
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

void ComputeVertexNormals(TriangleMesh& mesh, const Parallel& pool,
                          std::vector<Eigen::Vector3f>& sums) {
  const std::size_t n = mesh.num_vertices(), num_triangles = mesh.num_triangles();
  const auto parts = static_cast<std::size_t>(std::max(pool.threads(), 1));
  if (parts == 1 || num_triangles < kParallelNormalTriangles) {
    mesh.ComputeVertexNormals();
    return;
  }
  // Part 0 sums into mesh.normals, part p > 0 into sums[(p - 1) n, p n).
  mesh.normals.assign(n, Eigen::Vector3f::Zero());
  sums.assign((parts - 1) * n, Eigen::Vector3f::Zero());
  pool.For(0, static_cast<std::int64_t>(parts), 1, [&](std::int64_t p0, std::int64_t p1) {
    for (auto p = static_cast<std::size_t>(p0); p < static_cast<std::size_t>(p1); ++p) {
      SumFaceNormals(mesh.positions.data(), mesh.triangles.data(), num_triangles * p / parts,
                     num_triangles * (p + 1) / parts,
                     p == 0 ? mesh.normals.data() : sums.data() + (p - 1) * n);
    }
  });
  pool.For(0, static_cast<std::int64_t>(n), 4096, [&](std::int64_t v0, std::int64_t v1) {
    for (auto v = static_cast<std::size_t>(v0); v < static_cast<std::size_t>(v1); ++v) {
      Eigen::Vector3f sum = mesh.normals[v];
      for (std::size_t p = 1; p < parts; ++p) sum += sums[(p - 1) * n + v];
      mesh.normals[v] = UnitOrZero(sum);
    }
  });
}

}  // namespace telemesh
