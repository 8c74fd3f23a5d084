// Wavefront OBJ meshes: read (v, vt, vn, f with polygons split into fans; `v x y z r g b` colours)
// and write
// (.obj + .mtl + texture PNG). Texture coordinates: TriangleMesh::uvs have their origin at the
// top-left of the texture image (v grows down, as glTF); OBJ's vt has it at the bottom-left, so v
// is flipped on read and write.
#pragma once

#include <filesystem>
#include <span>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::io {

struct ObjData {
  TriangleMesh mesh;             // one vertex per distinct (v, vt, vn) corner
  std::size_t obj_vertices = 0;  // `v` lines in the file
  std::string material_library;  // mtllib, if any
};

Expected<ObjData> ParseObj(std::string_view text, std::string_view source_name = "obj");
Expected<ObjData> ReadObj(const std::filesystem::path& path);

// Writes `path` (.obj); with a texture also <stem>.mtl and <stem>.png beside it, referenced by
// name.
Status WriteObj(const std::filesystem::path& path, const TriangleMesh& mesh,
                const ColorImage* texture = nullptr);

}  // namespace telemesh::io
