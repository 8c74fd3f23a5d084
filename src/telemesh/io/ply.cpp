#include "telemesh/io/ply.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <string>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"
#include "telemesh/io/text_util.hpp"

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
  std::string h =
      fmt::format("element vertex {}\nproperty float x\nproperty float y\nproperty float z\n", n);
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
  const Attributes a{!mesh.normals.empty(), !mesh.colors.empty(), !mesh.uvs.empty(),
                     !mesh.source_camera.empty(), false};
  std::string header = "ply\nformat binary_little_endian 1.0\ncomment written by telemesh\n";
  header += VertexHeader(mesh.num_vertices(), a);
  header += fmt::format("element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
                        mesh.num_triangles());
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
  const Attributes a{!cloud.normals.empty(), !cloud.colors.empty(), false, false,
                     !cloud.labels.empty()};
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

// ------------------------------------------------------------------------------------------------
// reader

namespace telemesh::io {
namespace {

constexpr std::int64_t kMaxElements = std::int64_t{1} << 28;
constexpr std::size_t kMaxPlyHeader = 1 << 16;

enum class Scalar { kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };

bool ParseScalar(std::string_view s, Scalar& out) {
  if (s == "char" || s == "int8")
    out = Scalar::kI8;
  else if (s == "uchar" || s == "uint8")
    out = Scalar::kU8;
  else if (s == "short" || s == "int16")
    out = Scalar::kI16;
  else if (s == "ushort" || s == "uint16")
    out = Scalar::kU16;
  else if (s == "int" || s == "int32")
    out = Scalar::kI32;
  else if (s == "uint" || s == "uint32")
    out = Scalar::kU32;
  else if (s == "float" || s == "float32")
    out = Scalar::kF32;
  else if (s == "double" || s == "float64")
    out = Scalar::kF64;
  else
    return false;
  return true;
}

std::size_t ScalarSize(Scalar s) {
  switch (s) {
    case Scalar::kI8:
    case Scalar::kU8:
      return 1;
    case Scalar::kI16:
    case Scalar::kU16:
      return 2;
    case Scalar::kI32:
    case Scalar::kU32:
    case Scalar::kF32:
      return 4;
    case Scalar::kF64:
      return 8;
  }
  return 1;
}

struct Property {
  std::string name;
  Scalar type = Scalar::kF32;
  bool is_list = false;
  Scalar count_type = Scalar::kU8;
};

struct Element {
  std::string name;
  std::int64_t count = 0;
  std::vector<Property> props;
};

struct PlyLayout {
  PlyHeader header;
  std::vector<Element> elements;
};

Error PlyBad(const std::string& what) { return Error{ErrorCode::kCorrupt, what}; }

Expected<PlyLayout> ParseLayout(std::span<const std::uint8_t> bytes) {
  PlyLayout L;
  std::size_t pos = 0;
  int line_no = 0;
  bool ended = false, have_format = false;
  while (pos < bytes.size()) {
    if (pos > kMaxPlyHeader)
      return Unexpected(PlyBad("PLY header longer than 64 KiB (no end_header)"));
    std::size_t end = pos;
    while (end < bytes.size() && bytes[end] != '\n') ++end;
    std::string_view line(reinterpret_cast<const char*>(bytes.data()) + pos, end - pos);
    pos = end < bytes.size() ? end + 1 : end;
    ++line_no;
    line = Trim(line);
    if (line_no == 1) {
      if (line != "ply") return Unexpected(PlyBad("not a PLY file (first line is not 'ply')"));
      continue;
    }
    if (line.empty()) continue;
    const auto tok = SplitWhitespace(line);
    if (tok[0] == "comment" || tok[0] == "obj_info") continue;
    if (tok[0] == "end_header") {
      ended = true;
      break;
    }
    if (tok[0] == "format") {
      if (tok.size() < 2)
        return Unexpected(
            PlyBad(fmt::format("PLY header line {}: format without a value", line_no)));
      if (tok[1] == "ascii")
        L.header.format = PlyFormat::kAscii;
      else if (tok[1] == "binary_little_endian")
        L.header.format = PlyFormat::kBinaryLittleEndian;
      else if (tok[1] == "binary_big_endian")
        L.header.format = PlyFormat::kBinaryBigEndian;
      else
        return Unexpected(
            PlyBad(fmt::format("PLY header line {}: unknown format '{}'", line_no, tok[1])));
      have_format = true;
    } else if (tok[0] == "element") {
      if (tok.size() != 3)
        return Unexpected(
            PlyBad(fmt::format("PLY header line {}: 'element' needs a name and a count", line_no)));
      Element e;
      e.name = std::string(tok[1]);
      if (!ParseNumber(tok[2], e.count) || e.count < 0 || e.count > kMaxElements) {
        return Unexpected(
            Error{ErrorCode::kOutOfRange,
                  fmt::format("PLY header line {}: element {} count '{}' is not in 0..2^28",
                              line_no, e.name, tok[2])});
      }
      L.elements.push_back(std::move(e));
    } else if (tok[0] == "property") {
      if (L.elements.empty())
        return Unexpected(
            PlyBad(fmt::format("PLY header line {}: property before any element", line_no)));
      Property p;
      if (tok.size() == 5 && tok[1] == "list") {
        p.is_list = true;
        if (!ParseScalar(tok[2], p.count_type) || !ParseScalar(tok[3], p.type)) {
          return Unexpected(PlyBad(fmt::format("PLY header line {}: unknown list types '{} {}'",
                                               line_no, tok[2], tok[3])));
        }
        if (p.count_type == Scalar::kF32 || p.count_type == Scalar::kF64) {
          return Unexpected(PlyBad(fmt::format(
              "PLY header line {}: list count type '{}' is not an integer", line_no, tok[2])));
        }
        p.name = std::string(tok[4]);
      } else if (tok.size() == 3) {
        if (!ParseScalar(tok[1], p.type))
          return Unexpected(
              PlyBad(fmt::format("PLY header line {}: unknown type '{}'", line_no, tok[1])));
        p.name = std::string(tok[2]);
      } else {
        return Unexpected(
            PlyBad(fmt::format("PLY header line {}: malformed property '{}'", line_no, line)));
      }
      if (L.elements.back().props.size() >= 256)
        return Unexpected(PlyBad("PLY header: more than 256 properties"));
      L.elements.back().props.push_back(p);
    } else {
      return Unexpected(
          PlyBad(fmt::format("PLY header line {}: unknown keyword '{}'", line_no, tok[0])));
    }
  }
  if (!ended) return Unexpected(PlyBad("PLY header has no end_header (truncated)"));
  if (!have_format) return Unexpected(PlyBad("PLY header has no format line"));
  L.header.data_offset = pos;
  for (const Element& e : L.elements) {
    if (e.name == "vertex") {
      L.header.vertices = e.count;
      for (const Property& p : e.props) L.header.vertex_properties.push_back(p.name);
    }
    if (e.name == "face") L.header.faces = e.count;
  }
  return L;
}

// Reads scalars from binary (either endianness) or ascii data, with bounds checks.
class Cursor {
 public:
  Cursor(std::span<const std::uint8_t> data, PlyFormat format) : data_(data), format_(format) {}

  std::size_t remaining() const { return data_.size() - pos_; }
  // The next n bytes, or false when fewer are left.
  bool Take(std::size_t n, const std::uint8_t*& out) {
    if (remaining() < n) return false;
    out = data_.data() + pos_;
    pos_ += n;
    return true;
  }

  // false at the end of the data or on text that is not a number.
  bool Read(Scalar type, double& out) {
    if (format_ == PlyFormat::kAscii) return ReadText(out);
    const std::size_t n = ScalarSize(type);
    if (remaining() < n) return false;
    std::uint8_t b[8];
    std::memcpy(b, data_.data() + pos_, n);
    pos_ += n;
    if (format_ == PlyFormat::kBinaryBigEndian) std::reverse(b, b + n);
    switch (type) {
      case Scalar::kI8:
        out = static_cast<std::int8_t>(b[0]);
        break;
      case Scalar::kU8:
        out = b[0];
        break;
      case Scalar::kI16: {
        std::int16_t v;
        std::memcpy(&v, b, 2);
        out = v;
        break;
      }
      case Scalar::kU16: {
        std::uint16_t v;
        std::memcpy(&v, b, 2);
        out = v;
        break;
      }
      case Scalar::kI32: {
        std::int32_t v;
        std::memcpy(&v, b, 4);
        out = v;
        break;
      }
      case Scalar::kU32: {
        std::uint32_t v;
        std::memcpy(&v, b, 4);
        out = v;
        break;
      }
      case Scalar::kF32: {
        float v;
        std::memcpy(&v, b, 4);
        out = v;
        break;
      }
      case Scalar::kF64: {
        double v;
        std::memcpy(&v, b, 8);
        out = v;
        break;
      }
    }
    return true;
  }
  // A float property read as float directly so ascii text round-trips to the same bits.
  bool ReadFloat(Scalar type, float& out) {
    if (format_ == PlyFormat::kAscii && type == Scalar::kF32) {
      std::string_view tok;
      if (!NextToken(tok)) return false;
      return ParseNumber(tok, out);
    }
    double v;
    if (!Read(type, v)) return false;
    out = static_cast<float>(v);
    return true;
  }

 private:
  bool NextToken(std::string_view& tok) {
    while (pos_ < data_.size() && std::isspace(data_[pos_])) ++pos_;
    const std::size_t start = pos_;
    while (pos_ < data_.size() && !std::isspace(data_[pos_])) ++pos_;
    if (pos_ == start) return false;
    tok = std::string_view(reinterpret_cast<const char*>(data_.data()) + start, pos_ - start);
    return true;
  }
  bool ReadText(double& out) {
    std::string_view tok;
    if (!NextToken(tok)) return false;
    return ParseNumber(tok, out);
  }

  std::span<const std::uint8_t> data_;
  PlyFormat format_;
  std::size_t pos_ = 0;
};

// The fewest bytes one element can take, to bound counts against the data before allocating.
std::size_t MinElementBytes(const Element& e, PlyFormat format) {
  std::size_t n = 0;
  for (const Property& p : e.props) {
    if (format == PlyFormat::kAscii)
      n += 2;  // a digit and a separator
    else
      n += p.is_list ? ScalarSize(p.count_type) : ScalarSize(p.type);
  }
  return n;
}

enum Role { kNone, kX, kY, kZ, kNx, kNy, kNz, kR, kG, kB, kU, kV, kCam, kLabel };

Role VertexRole(const std::string& n) {
  if (n == "x") return kX;
  if (n == "y") return kY;
  if (n == "z") return kZ;
  if (n == "nx" || n == "normal_x") return kNx;
  if (n == "ny" || n == "normal_y") return kNy;
  if (n == "nz" || n == "normal_z") return kNz;
  if (n == "red" || n == "r" || n == "diffuse_red") return kR;
  if (n == "green" || n == "g" || n == "diffuse_green") return kG;
  if (n == "blue" || n == "b" || n == "diffuse_blue") return kB;
  if (n == "s" || n == "u" || n == "texture_u") return kU;
  if (n == "t" || n == "v" || n == "texture_v") return kV;
  if (n == "camera") return kCam;
  if (n == "label") return kLabel;
  return kNone;
}

std::uint8_t ToByte(double v, Scalar type) {
  // Colours stored as floats are in [0, 1].
  if (type == Scalar::kF32 || type == Scalar::kF64) v *= 255.0;
  if (!(v >= 0)) return 0;
  if (v > 255) return 255;
  return static_cast<std::uint8_t>(std::lround(v));
}

// Reads one scalar of `type` at `p` (either endianness) as double.
double LoadScalar(const std::uint8_t* p, Scalar type, bool big_endian) {
  std::uint8_t b[8];
  const std::size_t n = ScalarSize(type);
  std::memcpy(b, p, n);
  if (big_endian) std::reverse(b, b + n);
  switch (type) {
    case Scalar::kI8:
      return static_cast<std::int8_t>(b[0]);
    case Scalar::kU8:
      return b[0];
    case Scalar::kI16: {
      std::int16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case Scalar::kU16: {
      std::uint16_t v;
      std::memcpy(&v, b, 2);
      return v;
    }
    case Scalar::kI32: {
      std::int32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case Scalar::kU32: {
      std::uint32_t v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case Scalar::kF32: {
      float v;
      std::memcpy(&v, b, 4);
      return v;
    }
    case Scalar::kF64: {
      double v;
      std::memcpy(&v, b, 8);
      return v;
    }
  }
  return 0;
}

// The fast path of DecodePly: a binary vertex element without list properties. The caller has sized
// the attribute vectors and checked count * record size against the bytes left.
Status DecodeFixedVertices(Cursor& cur, const Element& e, const std::vector<Role>& roles,
                           bool big_endian, PlyData& out) {
  struct Slot {
    std::size_t offset;
    Scalar type;
    Role role;
  };
  std::vector<Slot> slots;
  std::size_t record = 0;
  for (std::size_t k = 0; k < e.props.size(); ++k) {
    if (roles[k] != kNone) slots.push_back({record, e.props[k].type, roles[k]});
    record += ScalarSize(e.props[k].type);
  }
  const std::size_t count = static_cast<std::size_t>(e.count);
  const std::uint8_t* base = nullptr;
  if (!cur.Take(count * record, base)) {
    return Unexpected(PlyBad(fmt::format("PLY vertex element needs {} bytes, {} left (truncated)",
                                         count * record, cur.remaining())));
  }
  TriangleMesh& m = out.mesh;
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint8_t* rec = base + i * record;
    for (const Slot& s : slots) {
      const std::uint8_t* p = rec + s.offset;
      if (s.type == Scalar::kF32 && !big_endian) {
        float f;
        std::memcpy(&f, p, 4);
        switch (s.role) {
          case kX:
            m.positions[i].x() = f;
            continue;
          case kY:
            m.positions[i].y() = f;
            continue;
          case kZ:
            m.positions[i].z() = f;
            continue;
          default:
            break;
        }
      }
      const double v = LoadScalar(p, s.type, big_endian);
      const auto f = static_cast<float>(v);
      switch (s.role) {
        case kX:
          m.positions[i].x() = f;
          break;
        case kY:
          m.positions[i].y() = f;
          break;
        case kZ:
          m.positions[i].z() = f;
          break;
        case kNx:
          if (!m.normals.empty()) m.normals[i].x() = f;
          break;
        case kNy:
          if (!m.normals.empty()) m.normals[i].y() = f;
          break;
        case kNz:
          if (!m.normals.empty()) m.normals[i].z() = f;
          break;
        case kU:
          if (!m.uvs.empty()) m.uvs[i].x() = f;
          break;
        case kV:
          if (!m.uvs.empty()) m.uvs[i].y() = f;
          break;
        case kR:
          if (!m.colors.empty()) m.colors[i].r = ToByte(v, s.type);
          break;
        case kG:
          if (!m.colors.empty()) m.colors[i].g = ToByte(v, s.type);
          break;
        case kB:
          if (!m.colors.empty()) m.colors[i].b = ToByte(v, s.type);
          break;
        case kCam:
          m.source_camera[i] = ToByte(v, Scalar::kU8);
          break;
        case kLabel:
          out.labels[i] = ToByte(v, Scalar::kU8);
          break;
        default:
          break;
      }
    }
  }
  return {};
}

}  // namespace

Expected<PlyHeader> ParsePlyHeader(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(PlyLayout L, ParseLayout(bytes));
  return L.header;
}

Expected<PlyData> DecodePly(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(PlyLayout L, ParseLayout(bytes));
  PlyData out;
  out.format = L.header.format;
  out.vertex_properties = L.header.vertex_properties;
  Cursor cur(bytes.subspan(L.header.data_offset), L.header.format);
  TriangleMesh& m = out.mesh;
  bool seen_vertex = false;
  for (const Element& e : L.elements) {
    const std::size_t count = static_cast<std::size_t>(e.count);
    const std::size_t min_bytes = MinElementBytes(e, L.header.format);
    if (min_bytes > 0 && count > cur.remaining() / min_bytes) {
      return Unexpected(PlyBad(
          fmt::format("PLY element {} announces {} entries but only {} bytes follow (truncated)",
                      e.name, count, cur.remaining())));
    }
    const bool is_vertex = e.name == "vertex";
    const bool is_face = e.name == "face";
    std::vector<Role> roles(e.props.size(), kNone);
    bool has[14] = {};
    if (is_vertex) {
      // A second vertex element would mix attribute arrays of different lengths (found by
      // fuzz_ply).
      if (seen_vertex) return Unexpected(PlyBad("PLY has more than one vertex element"));
      seen_vertex = true;
      for (std::size_t k = 0; k < e.props.size(); ++k) {
        if (!e.props[k].is_list) roles[k] = VertexRole(e.props[k].name);
        has[roles[k]] = true;
      }
      if (!has[kX] || !has[kY] || !has[kZ])
        return Unexpected(PlyBad("PLY vertex element has no x, y and z"));
      m.positions.resize(count);
      if (has[kNx] && has[kNy] && has[kNz]) m.normals.resize(count);
      if (has[kR] && has[kG] && has[kB]) m.colors.resize(count);
      if (has[kU] && has[kV]) m.uvs.resize(count);
      if (has[kCam]) m.source_camera.resize(count);
      if (has[kLabel]) out.labels.resize(count);
    }
    if (is_face) {
      out.has_faces = true;
      m.triangles.reserve(count);
    }
    if (is_vertex && L.header.format != PlyFormat::kAscii &&
        std::none_of(e.props.begin(), e.props.end(), [](const Property& p) { return p.is_list; })) {
      // Fixed-size binary vertices: one pass over the records with precomputed offsets, no
      // per-value dispatch on the element layout (10.6 -> 5.9 ms for 307k coloured points, bench/io
      // BM_DecodePly).
      TELEMESH_RETURN_IF_ERROR(
          DecodeFixedVertices(cur, e, roles, L.header.format == PlyFormat::kBinaryBigEndian, out));
      continue;
    }
    for (std::size_t i = 0; i < count; ++i) {
      for (std::size_t k = 0; k < e.props.size(); ++k) {
        const Property& p = e.props[k];
        if (p.is_list) {
          double nd = 0;
          if (!cur.Read(p.count_type, nd)) {
            return Unexpected(PlyBad(fmt::format(
                "PLY {} {}: data ends inside property {} (truncated)", e.name, i, p.name)));
          }
          if (nd < 0 || nd > 1024) {
            return Unexpected(PlyBad(fmt::format(
                "PLY {} {}: list {} has {} entries (allowed 0..1024)", e.name, i, p.name, nd)));
          }
          const std::size_t n = static_cast<std::size_t>(nd);
          const bool indices = is_face && (p.name == "vertex_indices" || p.name == "vertex_index");
          std::uint32_t first = 0, prev = 0;
          for (std::size_t j = 0; j < n; ++j) {
            double v = 0;
            if (!cur.Read(p.type, v)) {
              return Unexpected(PlyBad(fmt::format(
                  "PLY {} {}: data ends inside list {} (truncated)", e.name, i, p.name)));
            }
            if (!indices) continue;
            if (!(v >= 0) || v >= static_cast<double>(m.positions.size())) {
              return Unexpected(
                  PlyBad(fmt::format("PLY face {}: vertex index {} is not below the {} vertices", i,
                                     v, m.positions.size())));
            }
            const auto idx = static_cast<std::uint32_t>(v);
            if (j == 0)
              first = idx;
            else if (j >= 2)
              m.triangles.push_back({first, prev, idx});  // fan
            prev = idx;
          }
          continue;
        }
        if (is_vertex && (roles[k] == kX || roles[k] == kY || roles[k] == kZ || roles[k] == kNx ||
                          roles[k] == kNy || roles[k] == kNz || roles[k] == kU || roles[k] == kV)) {
          float f = 0;
          if (!cur.ReadFloat(p.type, f)) {
            return Unexpected(PlyBad(fmt::format(
                "PLY vertex {}: data ends or is not a number at property {}", i, p.name)));
          }
          switch (roles[k]) {
            case kX:
              m.positions[i].x() = f;
              break;
            case kY:
              m.positions[i].y() = f;
              break;
            case kZ:
              m.positions[i].z() = f;
              break;
            case kNx:
              if (!m.normals.empty()) m.normals[i].x() = f;
              break;
            case kNy:
              if (!m.normals.empty()) m.normals[i].y() = f;
              break;
            case kNz:
              if (!m.normals.empty()) m.normals[i].z() = f;
              break;
            case kU:
              if (!m.uvs.empty()) m.uvs[i].x() = f;
              break;
            case kV:
              if (!m.uvs.empty()) m.uvs[i].y() = f;
              break;
            default:
              break;
          }
          continue;
        }
        double v = 0;
        if (!cur.Read(p.type, v)) {
          return Unexpected(PlyBad(
              fmt::format("PLY {} {}: data ends or is not a number at property {} (truncated)",
                          e.name, i, p.name)));
        }
        if (!is_vertex) continue;
        switch (roles[k]) {
          case kR:
            if (!m.colors.empty()) m.colors[i].r = ToByte(v, p.type);
            break;
          case kG:
            if (!m.colors.empty()) m.colors[i].g = ToByte(v, p.type);
            break;
          case kB:
            if (!m.colors.empty()) m.colors[i].b = ToByte(v, p.type);
            break;
          case kCam:
            m.source_camera[i] = ToByte(v, Scalar::kU8);
            break;
          case kLabel:
            out.labels[i] = ToByte(v, Scalar::kU8);
            break;
          default:
            break;
        }
      }
    }
  }
  return out;
}

Expected<PlyData> ReadPly(const std::filesystem::path& path) {
  return DecodeFile(path, [](std::span<const std::uint8_t> bytes) { return DecodePly(bytes); });
}

Expected<PlyHeader> ReadPlyHeader(const std::filesystem::path& path) {
  return DecodeFile(path,
                    [](std::span<const std::uint8_t> bytes) { return ParsePlyHeader(bytes); });
}

PointCloud PlyToCloud(const PlyData& ply) {
  PointCloud c;
  c.positions = ply.mesh.positions;
  c.normals = ply.mesh.normals;
  c.colors = ply.mesh.colors;
  c.labels = ply.labels;
  return c;
}

}  // namespace telemesh::io
