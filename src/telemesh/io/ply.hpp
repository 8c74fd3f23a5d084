// PLY meshes and point clouds (binary little-endian on write).
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh::io {

// Binary little-endian PLY with every attribute the mesh has (normals, colours, uvs as s/t, source camera).
Expected<std::vector<std::uint8_t>> EncodePly(const TriangleMesh& mesh);
Expected<std::vector<std::uint8_t>> EncodePly(const PointCloud& cloud);
Status WritePly(const std::filesystem::path& path, const TriangleMesh& mesh);
Status WritePly(const std::filesystem::path& path, const PointCloud& cloud);

}  // namespace telemesh::io
