#include "telemesh/io/gltf.hpp"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

// tinygltf comes from Debian as a shared library built with its own image codecs; telemesh passes
// encoded PNG bytes through buffer views and decodes them itself, so stb is never needed here.
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wsign-conversion"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#include <tiny_gltf.h>
#pragma GCC diagnostic pop

#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace {

// Appends bytes to the single buffer as a new 4-byte aligned buffer view; returns its index.
int AddView(tinygltf::Model& model, const void* data, std::size_t n, int target) {
  auto& buf = model.buffers[0].data;
  while (buf.size() % 4 != 0) buf.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = buf.size();
  view.byteLength = n;
  if (target) view.target = target;
  const auto* b = static_cast<const std::uint8_t*>(data);
  buf.insert(buf.end(), b, b + n);
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size() - 1);
}

int AddAccessor(tinygltf::Model& model, int view, int component, int type, std::size_t count,
                bool normalized = false) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.normalized = normalized;
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size() - 1);
}

// memcpy of a whole accessor into a vector's storage; nothing for empty accessors (whose data() may
// be null).
void CopyBytes(void* dst, const std::vector<std::uint8_t>& src) {
  if (!src.empty()) std::memcpy(dst, src.data(), src.size());
}

bool NoImageDecode(tinygltf::Image*, const int, std::string*, std::string*, int, int,
                   const unsigned char*, int, void*) {
  return true;  // DecodeGlb decodes the bytes of the buffer view itself
}

// The bytes of an accessor whose elements are `elem_bytes` wide, checked against the buffer.
Expected<std::vector<std::uint8_t>> AccessorBytes(const tinygltf::Model& m, int index,
                                                  int component, int type, std::size_t elem_bytes,
                                                  std::size_t expect_count, const char* what) {
  if (index < 0 || static_cast<std::size_t>(index) >= m.accessors.size()) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("glTF: {} accessor {} does not exist", what, index));
  }
  const tinygltf::Accessor& a = m.accessors[static_cast<std::size_t>(index)];
  if (a.componentType != component || a.type != type) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("glTF: {} has component type {} / type {}, expected {} / {}", what,
                                 a.componentType, a.type, component, type));
  }
  if (expect_count != std::numeric_limits<std::size_t>::max() && a.count != expect_count) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("glTF: {} has {} elements, expected {}", what,
                                                      a.count, expect_count));
  }
  if (a.bufferView < 0 || static_cast<std::size_t>(a.bufferView) >= m.bufferViews.size()) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("glTF: {} has no valid buffer view", what));
  }
  const tinygltf::BufferView& v = m.bufferViews[static_cast<std::size_t>(a.bufferView)];
  if (v.buffer < 0 || static_cast<std::size_t>(v.buffer) >= m.buffers.size()) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("glTF: {} refers to a missing buffer", what));
  }
  const std::size_t stride = v.byteStride ? v.byteStride : elem_bytes;
  const auto& buf = m.buffers[static_cast<std::size_t>(v.buffer)].data;
  const std::size_t begin = v.byteOffset + a.byteOffset;
  if (a.count > (std::size_t{1} << 28) || stride < elem_bytes ||
      (a.count > 0 &&
       (begin > buf.size() || (a.count - 1) * stride + elem_bytes > buf.size() - begin ||
        a.byteOffset + (a.count - 1) * stride + elem_bytes > v.byteLength))) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("glTF: {} ({} elements) runs past its buffer", what, a.count));
  }
  std::vector<std::uint8_t> out(a.count * elem_bytes);
  for (std::size_t i = 0; i < a.count; ++i)
    std::memcpy(out.data() + i * elem_bytes, buf.data() + begin + i * stride, elem_bytes);
  return out;
}

// glTF requires NORMAL to be unit length (the validator's ACCESSOR_VECTOR3_NON_UNIT). True when
// every normal is unit or can be made so; `out` then holds the normalized copy, or stays empty when
// the normals are unit already. False (write no normals) when one is zero or not finite: there is
// no direction to write for it, and a viewer computes flat normals for a primitive without them.
bool UnitNormals(const std::vector<Eigen::Vector3f>& normals, std::vector<Eigen::Vector3f>& out) {
  constexpr float kTolerance = 1e-4f;  // the validator allows 5e-4 in the length
  bool all_unit = true;
  for (const Eigen::Vector3f& v : normals) {
    const float len = v.norm();
    if (!std::isfinite(len) || !(len > 0)) return false;
    all_unit = all_unit && std::abs(len - 1.0f) <= kTolerance;
  }
  if (all_unit) return true;
  out.resize(normals.size());
  for (std::size_t i = 0; i < normals.size(); ++i) out[i] = normals[i].normalized();
  return true;
}

}  // namespace

Expected<std::vector<std::uint8_t>> EncodeGlb(const TriangleMesh& mesh, const ColorImage* texture) {
  TELEMESH_RETURN_IF_ERROR(mesh.Validate());
  if (texture && mesh.uvs.empty())
    return MakeError(ErrorCode::kInvalidArgument, "glTF: a texture needs per-vertex uvs");
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "telemesh";
  model.buffers.emplace_back();
  tinygltf::Primitive prim;
  const std::size_t n = mesh.num_vertices();
  const int pos_view = AddView(model, mesh.positions.data(), n * 12, TINYGLTF_TARGET_ARRAY_BUFFER);
  const int pos =
      AddAccessor(model, pos_view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
  const Aabb box = mesh.Bounds();
  if (n > 0) {
    model.accessors[static_cast<std::size_t>(pos)].minValues = {box.min.x(), box.min.y(),
                                                                box.min.z()};
    model.accessors[static_cast<std::size_t>(pos)].maxValues = {box.max.x(), box.max.y(),
                                                                box.max.z()};
  }
  prim.attributes["POSITION"] = pos;
  std::vector<Eigen::Vector3f> unit_normals;
  if (!mesh.normals.empty() && UnitNormals(mesh.normals, unit_normals)) {
    const std::vector<Eigen::Vector3f>& normals =
        unit_normals.empty() ? mesh.normals : unit_normals;
    const int v = AddView(model, normals.data(), n * 12, TINYGLTF_TARGET_ARRAY_BUFFER);
    prim.attributes["NORMAL"] =
        AddAccessor(model, v, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
  }
  if (!mesh.colors.empty()) {
    // VEC3 of normalized unsigned bytes: 3-byte elements need a 4-byte stride in a vertex buffer.
    std::vector<std::uint8_t> rgba(n * 4, 255);
    for (std::size_t i = 0; i < n; ++i) std::memcpy(&rgba[i * 4], &mesh.colors[i], 3);
    const int v = AddView(model, rgba.data(), rgba.size(), TINYGLTF_TARGET_ARRAY_BUFFER);
    model.bufferViews[static_cast<std::size_t>(v)].byteStride = 4;
    prim.attributes["COLOR_0"] =
        AddAccessor(model, v, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC3, n, true);
  }
  if (!mesh.uvs.empty()) {
    const int v = AddView(model, mesh.uvs.data(), n * 8, TINYGLTF_TARGET_ARRAY_BUFFER);
    prim.attributes["TEXCOORD_0"] =
        AddAccessor(model, v, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, n);
  }
  if (!mesh.triangles.empty()) {
    const int v = AddView(model, mesh.triangles.data(), mesh.num_triangles() * 12,
                          TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    prim.indices = AddAccessor(model, v, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                               mesh.num_triangles() * 3);
    prim.mode = TINYGLTF_MODE_TRIANGLES;
  } else {
    prim.mode = TINYGLTF_MODE_POINTS;
  }
  tinygltf::Material mat;
  mat.name = "telemesh";
  mat.pbrMetallicRoughness.metallicFactor = 0.0;
  mat.pbrMetallicRoughness.roughnessFactor = 1.0;
  if (texture) {
    TELEMESH_ASSIGN_OR_RETURN(auto png, EncodePng(texture->view(), 6));
    tinygltf::Image img;
    img.bufferView = AddView(model, png.data(), png.size(), 0);
    img.mimeType = "image/png";
    img.width = texture->width();
    img.height = texture->height();
    model.images.push_back(img);
    tinygltf::Sampler s;
    s.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
    s.minFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
    s.wrapS = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    s.wrapT = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    model.samplers.push_back(s);
    tinygltf::Texture t;
    t.source = 0;
    t.sampler = 0;
    model.textures.push_back(t);
    mat.pbrMetallicRoughness.baseColorTexture.index = 0;
  }
  model.materials.push_back(mat);
  prim.material = 0;
  tinygltf::Mesh gm;
  gm.primitives.push_back(prim);
  model.meshes.push_back(gm);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;
  std::ostringstream os;
  tinygltf::TinyGLTF gltf;
  if (!gltf.WriteGltfSceneToStream(&model, os, false, true))
    return MakeError(ErrorCode::kInternal, "glTF: tinygltf could not write");
  const std::string s = os.str();
  return std::vector<std::uint8_t>(s.begin(), s.end());
}

Status WriteGlb(const std::filesystem::path& path, const TriangleMesh& mesh,
                const ColorImage* texture) {
  auto bytes = EncodeGlb(mesh, texture);
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

Expected<GltfMesh> DecodeGlb(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < 20 || std::memcmp(bytes.data(), "glTF", 4) != 0) {
    return MakeError(ErrorCode::kCorrupt, "not a GLB file (no 'glTF' magic)");
  }
  if (bytes.size() > std::numeric_limits<unsigned>::max())
    return MakeError(ErrorCode::kOutOfRange, "GLB larger than 4 GiB");
  tinygltf::Model m;
  tinygltf::TinyGLTF gltf;
  gltf.SetImageLoader(NoImageDecode, nullptr);
  std::string err, warn;
  bool loaded = false;
  try {
    loaded = gltf.LoadBinaryFromMemory(&m, &err, &warn, bytes.data(),
                                       static_cast<unsigned>(bytes.size()));
  } catch (const std::exception& e) {
    // tinygltf 2.5 indexes some arrays of malformed files with .at(): the exception is its error.
    return MakeError(ErrorCode::kCorrupt, fmt::format("bad GLB: {}", e.what()));
  }
  if (!loaded) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("bad GLB: {}", err.empty() ? warn : err));
  }
  if (m.meshes.empty() || m.meshes[0].primitives.empty())
    return MakeError(ErrorCode::kNotFound, "GLB has no mesh");
  const tinygltf::Primitive& p = m.meshes[0].primitives[0];
  GltfMesh out;
  TriangleMesh& mesh = out.mesh;
  auto attr = [&](const char* name) {
    auto it = p.attributes.find(name);
    return it == p.attributes.end() ? -1 : it->second;
  };
  const auto any = std::numeric_limits<std::size_t>::max();
  TELEMESH_ASSIGN_OR_RETURN(
      auto pb, AccessorBytes(m, attr("POSITION"), TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3,
                             12, any, "POSITION"));
  const std::size_t n = pb.size() / 12;
  mesh.positions.resize(n);
  CopyBytes(mesh.positions.data(), pb);
  if (attr("NORMAL") >= 0) {
    TELEMESH_ASSIGN_OR_RETURN(
        auto b, AccessorBytes(m, attr("NORMAL"), TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3,
                              12, n, "NORMAL"));
    mesh.normals.resize(n);
    CopyBytes(mesh.normals.data(), b);
  }
  if (attr("COLOR_0") >= 0) {
    TELEMESH_ASSIGN_OR_RETURN(
        auto b, AccessorBytes(m, attr("COLOR_0"), TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                              TINYGLTF_TYPE_VEC3, 3, n, "COLOR_0"));
    mesh.colors.resize(n);
    CopyBytes(mesh.colors.data(), b);
  }
  if (attr("TEXCOORD_0") >= 0) {
    TELEMESH_ASSIGN_OR_RETURN(auto b,
                              AccessorBytes(m, attr("TEXCOORD_0"), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                            TINYGLTF_TYPE_VEC2, 8, n, "TEXCOORD_0"));
    mesh.uvs.resize(n);
    CopyBytes(mesh.uvs.data(), b);
  }
  if (p.indices >= 0) {
    if (p.mode != TINYGLTF_MODE_TRIANGLES)
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("glTF primitive mode {} is not triangles", p.mode));
    TELEMESH_ASSIGN_OR_RETURN(auto b,
                              AccessorBytes(m, p.indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                                            TINYGLTF_TYPE_SCALAR, 4, any, "indices"));
    if (b.size() % 12 != 0)
      return MakeError(ErrorCode::kCorrupt, "glTF: index count is not a multiple of 3");
    mesh.triangles.resize(b.size() / 12);
    CopyBytes(mesh.triangles.data(), b);
  }
  TELEMESH_RETURN_IF_ERROR(mesh.Validate());
  if (!m.images.empty()) {
    const tinygltf::Image& img = m.images[0];
    if (img.bufferView < 0 || static_cast<std::size_t>(img.bufferView) >= m.bufferViews.size()) {
      return MakeError(ErrorCode::kUnsupported,
                       "glTF: only textures embedded in buffer views are read");
    }
    const tinygltf::BufferView& v = m.bufferViews[static_cast<std::size_t>(img.bufferView)];
    if (v.buffer < 0 || static_cast<std::size_t>(v.buffer) >= m.buffers.size())
      return MakeError(ErrorCode::kCorrupt, "glTF: image buffer missing");
    const auto& buf = m.buffers[static_cast<std::size_t>(v.buffer)].data;
    if (v.byteOffset > buf.size() || v.byteLength > buf.size() - v.byteOffset) {
      return MakeError(ErrorCode::kCorrupt, "glTF: image runs past its buffer");
    }
    const std::span<const std::uint8_t> ib(buf.data() + v.byteOffset, v.byteLength);
    auto decoded = img.mimeType == "image/jpeg" ? DecodeJpeg(ib) : DecodePngRgb(ib);
    if (!decoded) return Unexpected(decoded.error().WithContext("glTF texture"));
    out.texture = std::move(*decoded);
  }
  return out;
}

Expected<GltfMesh> ReadGlb(const std::filesystem::path& path) {
  return DecodeFile(path, [](std::span<const std::uint8_t> bytes) { return DecodeGlb(bytes); });
}

}  // namespace telemesh::io
