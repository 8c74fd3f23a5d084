#include "telemesh/io/ply.hpp"

#include <cstring>
#include <string>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"

namespace telemesh::io {
namespace {

template <typename T>
void Put(std::vector<std::uint8_t>& out, const T& v) {
  const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
  out.insert(out.end(), p, p + sizeof(T));
}

struct Attributes {
  bool normals, colors, uvs, source_camera, labels;
};

std::string VertexHeader(std::size_t n, const Attributes& a) {
  std::string h = fmt::format("element vertex {}\nproperty float x\nproperty float y\nproperty float z\n", n);
  if (a.normals) h += "property float nx\nproperty float ny\nproperty float nz\n";
  if (a.colors) h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (a.uvs) h += "property float s\nproperty float t\n";
  if (a.source_camera) h += "property uchar camera\n";
  if (a.labels) h += "property uchar label\n";
  return h;
}

void PutVertices(std::vector<std::uint8_t>& out, const std::vector<Eigen::Vector3f>& positions,
                 const std::vector<Eigen::Vector3f>& normals, const std::vector<Rgb8>& colors,
                 const std::vector<Eigen::Vector2f>* uvs, const std::vector<std::uint8_t>* bytes) {
  for (std::size_t i = 0; i < positions.size(); ++i) {
    for (int k = 0; k < 3; ++k) Put(out, positions[i][k]);
    if (!normals.empty())
      for (int k = 0; k < 3; ++k) Put(out, normals[i][k]);
    if (!colors.empty()) {
      Put(out, colors[i].r);
      Put(out, colors[i].g);
      Put(out, colors[i].b);
    }
    if (uvs && !uvs->empty()) {
      Put(out, (*uvs)[i].x());
      Put(out, (*uvs)[i].y());
    }
    if (bytes && !bytes->empty()) Put(out, (*bytes)[i]);
  }
}

std::vector<std::uint8_t> WithHeader(const std::string& header) {
  std::vector<std::uint8_t> out(header.begin(), header.end());
  return out;
}

}  // namespace

Expected<std::vector<std::uint8_t>> EncodePly(const TriangleMesh& mesh) {
  TELEMESH_RETURN_IF_ERROR(mesh.Validate());
  const Attributes a{!mesh.normals.empty(), !mesh.colors.empty(), !mesh.uvs.empty(), !mesh.source_camera.empty(),
                     false};
  std::string header = "ply\nformat binary_little_endian 1.0\ncomment written by telemesh\n";
  header += VertexHeader(mesh.num_vertices(), a);
  header += fmt::format("element face {}\nproperty list uchar uint vertex_indices\nend_header\n", mesh.num_triangles());
  auto out = WithHeader(header);
  PutVertices(out, mesh.positions, mesh.normals, mesh.colors, &mesh.uvs, &mesh.source_camera);
  for (const Triangle& t : mesh.triangles) {
    Put(out, std::uint8_t{3});
    for (std::uint32_t v : t) Put(out, v);
  }
  return out;
}

Expected<std::vector<std::uint8_t>> EncodePly(const PointCloud& cloud) {
  TELEMESH_RETURN_IF_ERROR(cloud.Validate());
  const Attributes a{!cloud.normals.empty(), !cloud.colors.empty(), false, false, !cloud.labels.empty()};
  std::string header = "ply\nformat binary_little_endian 1.0\ncomment written by telemesh\n";
  header += VertexHeader(cloud.size(), a) + "end_header\n";
  auto out = WithHeader(header);
  PutVertices(out, cloud.positions, cloud.normals, cloud.colors, nullptr, &cloud.labels);
  return out;
}

Status WritePly(const std::filesystem::path& path, const TriangleMesh& mesh) {
  auto bytes = EncodePly(mesh);
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

Status WritePly(const std::filesystem::path& path, const PointCloud& cloud) {
  auto bytes = EncodePly(cloud);
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

}  // namespace telemesh::io
