// glTF 2.0 binary (.glb) through tinygltf: one mesh, one primitive, positions, normals, COLOR_0
// (8-bit), TEXCOORD_0 and 32-bit indices, with the texture embedded as PNG. Triangles, or points
// when the mesh has none. NORMAL is written normalized (glTF requires unit normals), and left out
// when a normal is zero or not finite. TriangleMesh::uvs use glTF's convention (origin at the
// texture's top-left), so they are stored as they are.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::io {

struct GltfMesh {
  TriangleMesh mesh;
  ColorImage texture;  // empty when the file has none
};

Expected<std::vector<std::uint8_t>> EncodeGlb(const TriangleMesh& mesh,
                                              const ColorImage* texture = nullptr);
Status WriteGlb(const std::filesystem::path& path, const TriangleMesh& mesh,
                const ColorImage* texture = nullptr);

// Reads the first primitive of the first mesh (what EncodeGlb writes). Every accessor is checked
// against its buffer before it is read.
Expected<GltfMesh> DecodeGlb(std::span<const std::uint8_t> bytes);
Expected<GltfMesh> ReadGlb(const std::filesystem::path& path);

}  // namespace telemesh::io
