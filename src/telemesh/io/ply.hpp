// PLY meshes and point clouds: read ascii, binary little- and big-endian; write binary
// little-endian.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh::io {

// Binary little-endian PLY with every attribute the mesh has (normals, colours, uvs as s/t, source
// camera).
Expected<std::vector<std::uint8_t>> EncodePly(const TriangleMesh& mesh);
Expected<std::vector<std::uint8_t>> EncodePly(const PointCloud& cloud);
Status WritePly(const std::filesystem::path& path, const TriangleMesh& mesh);
Status WritePly(const std::filesystem::path& path, const PointCloud& cloud);

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

// What a PLY header says, without reading the data.
struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::int64_t vertices = 0;
  std::int64_t faces = 0;
  std::vector<std::string> vertex_properties;
  std::size_t data_offset = 0;
};

// A decoded PLY. Vertex properties kept: x y z; nx ny nz; red green blue (also r g b, diffuse_*); s
// t (also u v, texture_u texture_v); camera; label. Faces (vertex_indices or vertex_index) with
// more than three corners are split into fans. Other elements and properties are skipped. Decoders
// check every count against the bytes left before allocating (docs/CONTRIBUTING.md, "Errors and
// untrusted input").
struct PlyData {
  PlyFormat format = PlyFormat::kAscii;
  TriangleMesh mesh;                 // triangles empty for a point cloud
  std::vector<std::uint8_t> labels;  // per-vertex `label`, or empty
  bool has_faces = false;            // the file has a face element (possibly empty)
  std::vector<std::string> vertex_properties;
};

Expected<PlyHeader> ParsePlyHeader(std::span<const std::uint8_t> bytes);
Expected<PlyData> DecodePly(std::span<const std::uint8_t> bytes);
// The error names the file.
Expected<PlyData> ReadPly(const std::filesystem::path& path);
Expected<PlyHeader> ReadPlyHeader(const std::filesystem::path& path);
// The vertices as a cloud (positions, normals, colours, labels).
PointCloud PlyToCloud(const PlyData& ply);

}  // namespace telemesh::io
