#include "telemesh/io/obj.hpp"

#include <cmath>
#include <map>
#include <tuple>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/text_util.hpp"

namespace telemesh::io {
namespace {

constexpr std::size_t kMaxObjElements = std::size_t{1} << 28;

// An OBJ index (1-based, or negative from the end) -> 0-based, checked against `count`.
bool ResolveIndex(std::string_view s, std::size_t count, std::size_t& out) {
  long long v = 0;
  if (!ParseNumber(s, v) || v == 0) return false;
  const long long idx = v > 0 ? v - 1 : static_cast<long long>(count) + v;
  if (idx < 0 || static_cast<std::size_t>(idx) >= count) return false;
  out = static_cast<std::size_t>(idx);
  return true;
}

}  // namespace

Expected<ObjData> ParseObj(std::string_view text, std::string_view source) {
  std::vector<Eigen::Vector3f> v, vn;
  std::vector<Rgb8> vc;
  std::vector<Eigen::Vector2f> vt;
  ObjData out;
  TriangleMesh& m = out.mesh;
  std::map<std::tuple<std::size_t, std::size_t, std::size_t>, std::uint32_t> corners;
  std::vector<Triangle> raw_triangles;     // in `v` indices, for files without vt/vn
  std::vector<std::size_t> corner_vertex;  // the `v` index of each output vertex
  bool any_vt = false, any_vn = false;
  const auto lines = SplitLines(text);
  auto bad = [&](std::size_t li, const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}:{}: {}", source, li + 1, what));
  };
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const std::string_view line = Trim(lines[li]);
    if (line.empty() || line.front() == '#') continue;
    const auto tok = SplitWhitespace(line);
    const std::string_view key = tok[0];
    auto floats = [&](std::size_t first, std::size_t n, float* dst) {
      for (std::size_t k = 0; k < n; ++k) {
        if (first + k >= tok.size() || !ParseNumber(tok[first + k], dst[k]) ||
            !std::isfinite(dst[k]))
          return false;
      }
      return true;
    };
    if (key == "v") {
      float p[6];
      if (!floats(1, 3, p)) return bad(li, "vertex needs 3 numbers");
      v.emplace_back(p[0], p[1], p[2]);
      if (tok.size() >= 7 && floats(4, 3, p + 3)) {
        vc.resize(v.size() - 1);
        auto c = [](float f) {
          return static_cast<std::uint8_t>(std::lround(std::clamp(f, 0.0f, 1.0f) * 255.0f));
        };
        vc.push_back({c(p[3]), c(p[4]), c(p[5])});
      }
      if (v.size() > kMaxObjElements) return bad(li, "more than 2^28 vertices");
    } else if (key == "vt") {
      float p[2];
      if (!floats(1, 2, p)) return bad(li, "texture coordinate needs 2 numbers");
      vt.emplace_back(p[0], 1.0f - p[1]);
    } else if (key == "vn") {
      float p[3];
      if (!floats(1, 3, p)) return bad(li, "normal needs 3 numbers");
      vn.emplace_back(p[0], p[1], p[2]);
    } else if (key == "f") {
      if (tok.size() < 4)
        return bad(li, fmt::format("face has {} corners, needs at least 3", tok.size() - 1));
      std::vector<std::uint32_t> face, raw;
      for (std::size_t k = 1; k < tok.size(); ++k) {
        const std::string_view c = tok[k];
        const std::size_t s1 = c.find('/');
        const std::size_t s2 =
            s1 == std::string_view::npos ? std::string_view::npos : c.find('/', s1 + 1);
        std::size_t iv = 0, it = SIZE_MAX, in = SIZE_MAX;
        if (!ResolveIndex(c.substr(0, s1), v.size(), iv)) {
          return bad(li, fmt::format("corner '{}': vertex index is not in 1..{}", c, v.size()));
        }
        if (s1 != std::string_view::npos) {
          const std::string_view ts =
              c.substr(s1 + 1, s2 == std::string_view::npos ? std::string_view::npos : s2 - s1 - 1);
          if (!ts.empty() && !ResolveIndex(ts, vt.size(), it))
            return bad(li, fmt::format("corner '{}': bad texture index", c));
          if (s2 != std::string_view::npos && !ResolveIndex(c.substr(s2 + 1), vn.size(), in)) {
            return bad(li, fmt::format("corner '{}': bad normal index", c));
          }
        }
        any_vt |= it != SIZE_MAX;
        any_vn |= in != SIZE_MAX;
        const auto key3 = std::make_tuple(iv, it, in);
        auto [pos, inserted] =
            corners.try_emplace(key3, static_cast<std::uint32_t>(m.positions.size()));
        if (inserted) {
          m.positions.push_back(v[iv]);
          m.uvs.push_back(it != SIZE_MAX ? vt[it] : Eigen::Vector2f::Zero());
          m.normals.push_back(in != SIZE_MAX ? vn[in] : Eigen::Vector3f::Zero());
          corner_vertex.push_back(iv);
        }
        face.push_back(pos->second);
        raw.push_back(static_cast<std::uint32_t>(iv));
      }
      for (std::size_t k = 2; k < face.size(); ++k) {
        m.triangles.push_back({face[0], face[k - 1], face[k]});
        raw_triangles.push_back({raw[0], raw[k - 1], raw[k]});
      }
      if (m.triangles.size() > kMaxObjElements) return bad(li, "more than 2^28 triangles");
    } else if (key == "mtllib" && tok.size() >= 2) {
      out.material_library = std::string(tok[1]);
    }
    // o, g, s, usemtl, l, p: not needed for geometry.
  }
  // Colours last: `v` lines may gain colours after the faces that use them (found by fuzz_obj).
  if (!vc.empty()) {
    m.colors.resize(m.positions.size());
    for (std::size_t k = 0; k < corner_vertex.size(); ++k)
      m.colors[k] = corner_vertex[k] < vc.size() ? vc[corner_vertex[k]] : Rgb8{};
  }
  if (!any_vt) m.uvs.clear();
  if (!any_vn) m.normals.clear();
  if (!any_vt && !any_vn) {
    // Positions only: keep the file's vertices and indices as they are (unused vertices included).
    m.triangles = std::move(raw_triangles);
    m.positions = v;
    vc.resize(vc.empty() ? 0 : v.size());  // vertices after the last coloured one are black
    m.colors = vc;
    m.uvs.clear();
    m.normals.clear();
  }
  out.obj_vertices = v.size();
  return out;
}

Expected<ObjData> ReadObj(const std::filesystem::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(path, std::uint64_t{1} << 31));
  return ParseObj(text, path.string());
}

Status WriteObj(const std::filesystem::path& path, const TriangleMesh& mesh,
                const ColorImage* texture) {
  TELEMESH_RETURN_IF_ERROR(mesh.Validate());
  if (texture && mesh.uvs.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: a texture needs per-vertex uvs", path.string()));
  }
  std::string text = "# written by telemesh\n";
  const std::string stem = path.stem().string();
  if (texture) {
    text += fmt::format("mtllib {}.mtl\nusemtl textured\n", stem);
    const std::string mtl = fmt::format(
        "newmtl textured\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd {}.png\n", stem);
    TELEMESH_RETURN_IF_ERROR(
        WriteFileAtomic(path.parent_path() / (stem + ".mtl"), std::string_view(mtl)));
    TELEMESH_RETURN_IF_ERROR(
        WriteColorImage(path.parent_path() / (stem + ".png"), texture->view()));
  }
  for (std::size_t i = 0; i < mesh.num_vertices(); ++i) {
    const Eigen::Vector3f& p = mesh.positions[i];
    if (!mesh.colors.empty()) {
      const Rgb8 c = mesh.colors[i];
      text += fmt::format("v {} {} {} {} {} {}\n", p.x(), p.y(), p.z(), c.r / 255.0f, c.g / 255.0f,
                          c.b / 255.0f);
    } else {
      text += fmt::format("v {} {} {}\n", p.x(), p.y(), p.z());
    }
  }
  for (const auto& t : mesh.uvs) text += fmt::format("vt {} {}\n", t.x(), 1.0f - t.y());
  for (const auto& n : mesh.normals) text += fmt::format("vn {} {} {}\n", n.x(), n.y(), n.z());
  const bool uv = !mesh.uvs.empty(), nrm = !mesh.normals.empty();
  for (const Triangle& t : mesh.triangles) {
    text += "f";
    for (std::uint32_t i : t) {
      const std::uint32_t k = i + 1;
      if (uv && nrm)
        text += fmt::format(" {}/{}/{}", k, k, k);
      else if (uv)
        text += fmt::format(" {}/{}", k, k);
      else if (nrm)
        text += fmt::format(" {}//{}", k, k);
      else
        text += fmt::format(" {}", k);
    }
    text += "\n";
  }
  return WriteFileAtomic(path, std::string_view(text));
}

}  // namespace telemesh::io
