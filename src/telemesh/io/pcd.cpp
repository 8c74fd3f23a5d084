#include "telemesh/io/pcd.hpp"

#include <lzf.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"
#include "telemesh/io/text_util.hpp"

namespace telemesh::io {
namespace {

// Largest cloud any reader allocates (the same bound as images: 2^28 points).
constexpr std::int64_t kMaxPoints = std::int64_t{1} << 28;
constexpr std::size_t kMaxHeaderBytes = 1 << 16;
constexpr std::size_t kMaxFields = 256;

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  std::size_t offset = 0;  // byte offset within a point record (binary) or value index (ascii)
  std::size_t value_index = 0;
};

struct Layout {
  PcdHeader header;
  std::vector<Field> fields;
  std::size_t point_bytes = 0;
  std::size_t values_per_point = 0;
  Transform3d viewpoint;
};

Error BadPcd(const std::string& what) { return Error{ErrorCode::kCorrupt, what}; }

Expected<Layout> ParseLayout(std::span<const std::uint8_t> bytes) {
  Layout L;
  PcdHeader& h = L.header;
  std::size_t pos = 0;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  bool have_data = false, have_width = false, have_height = false, have_points = false;
  int line_no = 0;
  while (pos < bytes.size() && !have_data) {
    if (pos > kMaxHeaderBytes)
      return Unexpected(BadPcd("PCD header longer than 64 KiB (no DATA line)"));
    std::size_t end = pos;
    while (end < bytes.size() && bytes[end] != '\n') ++end;
    std::string_view line(reinterpret_cast<const char*>(bytes.data()) + pos, end - pos);
    pos = end < bytes.size() ? end + 1 : end;
    ++line_no;
    line = Trim(line);
    if (line.empty() || line.front() == '#') continue;
    const std::vector<std::string_view> tok = SplitWhitespace(line);
    const std::string_view key = tok[0];
    auto need = [&](std::size_t n) -> Status {
      if (tok.size() < n + 1) {
        return Unexpected(BadPcd(fmt::format("PCD header line {}: {} needs {} value(s), has {}",
                                             line_no, key, n, tok.size() - 1)));
      }
      return {};
    };
    auto int_value = [&](std::string_view s, std::int64_t lo, std::int64_t hi,
                         const char* what) -> Expected<std::int64_t> {
      std::int64_t v = 0;
      if (!ParseNumber(s, v) || v < lo || v > hi) {
        return Unexpected(Error{
            ErrorCode::kOutOfRange,
            fmt::format("PCD header line {}: {} '{}' is not in {}..{}", line_no, what, s, lo, hi)});
      }
      return v;
    };
    if (key == "VERSION") {
      TELEMESH_RETURN_IF_ERROR(need(1));
      h.version = std::string(tok[1]);
    } else if (key == "FIELDS" || key == "COLUMNS") {
      if (tok.size() - 1 > kMaxFields)
        return Unexpected(
            BadPcd(fmt::format("PCD header: {} fields (limit {})", tok.size() - 1, kMaxFields)));
      for (std::size_t i = 1; i < tok.size(); ++i) h.fields.emplace_back(tok[i]);
    } else if (key == "SIZE") {
      for (std::size_t i = 1; i < tok.size(); ++i) {
        TELEMESH_ASSIGN_OR_RETURN(std::int64_t v, int_value(tok[i], 1, 8, "SIZE"));
        if (v != 1 && v != 2 && v != 4 && v != 8)
          return Unexpected(BadPcd(fmt::format("PCD header: SIZE {} is not 1, 2, 4 or 8", v)));
        sizes.push_back(static_cast<int>(v));
      }
    } else if (key == "TYPE") {
      for (std::size_t i = 1; i < tok.size(); ++i) {
        if (tok[i].size() != 1 || (tok[i][0] != 'F' && tok[i][0] != 'I' && tok[i][0] != 'U')) {
          return Unexpected(BadPcd(fmt::format("PCD header: TYPE '{}' is not F, I or U", tok[i])));
        }
        types.push_back(tok[i][0]);
      }
    } else if (key == "COUNT") {
      for (std::size_t i = 1; i < tok.size(); ++i) {
        TELEMESH_ASSIGN_OR_RETURN(std::int64_t v, int_value(tok[i], 1, 1 << 16, "COUNT"));
        counts.push_back(static_cast<int>(v));
      }
    } else if (key == "WIDTH") {
      TELEMESH_RETURN_IF_ERROR(need(1));
      TELEMESH_ASSIGN_OR_RETURN(h.width, int_value(tok[1], 0, kMaxPoints, "WIDTH"));
      have_width = true;
    } else if (key == "HEIGHT") {
      TELEMESH_RETURN_IF_ERROR(need(1));
      TELEMESH_ASSIGN_OR_RETURN(h.height, int_value(tok[1], 0, kMaxPoints, "HEIGHT"));
      have_height = true;
    } else if (key == "POINTS") {
      TELEMESH_RETURN_IF_ERROR(need(1));
      TELEMESH_ASSIGN_OR_RETURN(h.points, int_value(tok[1], 0, kMaxPoints, "POINTS"));
      have_points = true;
    } else if (key == "VIEWPOINT") {
      TELEMESH_RETURN_IF_ERROR(need(7));
      double v[7];
      for (int i = 0; i < 7; ++i) {
        if (!ParseNumber(tok[static_cast<std::size_t>(i + 1)], v[i]) || !std::isfinite(v[i])) {
          return Unexpected(BadPcd(fmt::format("PCD header: VIEWPOINT value '{}' is not a number",
                                               tok[static_cast<std::size_t>(i + 1)])));
        }
      }
      const Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
      if (q.norm() < 1e-9) return Unexpected(BadPcd("PCD header: VIEWPOINT quaternion is zero"));
      L.viewpoint = Transform3d::FromQuaternion(q, Eigen::Vector3d(v[0], v[1], v[2]));
    } else if (key == "DATA") {
      TELEMESH_RETURN_IF_ERROR(need(1));
      if (tok[1] == "ascii")
        h.encoding = PcdEncoding::kAscii;
      else if (tok[1] == "binary")
        h.encoding = PcdEncoding::kBinary;
      else if (tok[1] == "binary_compressed")
        h.encoding = PcdEncoding::kBinaryCompressed;
      else
        return Unexpected(
            Error{ErrorCode::kUnsupported,
                  fmt::format("PCD DATA '{}' is not ascii, binary or binary_compressed", tok[1])});
      have_data = true;
    } else {
      return Unexpected(BadPcd(fmt::format("PCD header line {}: unknown key '{}'", line_no, key)));
    }
  }
  if (!have_data)
    return Unexpected(BadPcd("PCD header has no DATA line (truncated or not a PCD file)"));
  h.data_offset = pos;
  if (h.fields.empty()) return Unexpected(BadPcd("PCD header has no FIELDS"));
  const std::size_t nf = h.fields.size();
  if (counts.empty()) counts.assign(nf, 1);
  if (sizes.size() != nf || types.size() != nf || counts.size() != nf) {
    return Unexpected(
        BadPcd(fmt::format("PCD header: {} FIELDS but {} SIZE, {} TYPE, {} COUNT values", nf,
                           sizes.size(), types.size(), counts.size())));
  }
  if (!have_width) return Unexpected(BadPcd("PCD header has no WIDTH"));
  if (!have_height) h.height = 1;
  if (!have_points) h.points = h.width * h.height;
  if (h.width * h.height != h.points) {
    return Unexpected(BadPcd(
        fmt::format("PCD header: WIDTH {} x HEIGHT {} != POINTS {}", h.width, h.height, h.points)));
  }
  for (std::size_t i = 0; i < nf; ++i) {
    Field f;
    f.name = h.fields[i];
    f.size = sizes[i];
    f.type = types[i];
    f.count = counts[i];
    if (f.type == 'F' && f.size != 4 && f.size != 8) {
      return Unexpected(BadPcd(
          fmt::format("PCD header: field '{}' is F of size {} (only 4 or 8)", f.name, f.size)));
    }
    f.offset = L.point_bytes;
    f.value_index = L.values_per_point;
    L.point_bytes += static_cast<std::size_t>(f.size) * static_cast<std::size_t>(f.count);
    L.values_per_point += static_cast<std::size_t>(f.count);
    L.fields.push_back(f);
  }
  return L;
}

double ReadValue(const std::uint8_t* p, char type, int size) {
  switch (type) {
    case 'F':
      if (size == 4) {
        float v;
        std::memcpy(&v, p, 4);
        return v;
      }
      {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    case 'I':
      switch (size) {
        case 1: {
          std::int8_t v;
          std::memcpy(&v, p, 1);
          return v;
        }
        case 2: {
          std::int16_t v;
          std::memcpy(&v, p, 2);
          return v;
        }
        case 4: {
          std::int32_t v;
          std::memcpy(&v, p, 4);
          return v;
        }
        default: {
          std::int64_t v;
          std::memcpy(&v, p, 8);
          return static_cast<double>(v);
        }
      }
    default:
      switch (size) {
        case 1:
          return p[0];
        case 2: {
          std::uint16_t v;
          std::memcpy(&v, p, 2);
          return v;
        }
        case 4: {
          std::uint32_t v;
          std::memcpy(&v, p, 4);
          return v;
        }
        default: {
          std::uint64_t v;
          std::memcpy(&v, p, 8);
          return static_cast<double>(v);
        }
      }
  }
}

// The 32 bits of an rgb/rgba field, which PCL stores as a float or uint32 holding 0xAARRGGBB.
std::uint32_t PackedBits(const std::uint8_t* p, int size) {
  std::uint32_t v = 0;
  if (size == 4) std::memcpy(&v, p, 4);
  return v;
}

Rgb8 Unpack(std::uint32_t v) {
  return {static_cast<std::uint8_t>((v >> 16) & 0xFF), static_cast<std::uint8_t>((v >> 8) & 0xFF),
          static_cast<std::uint8_t>(v & 0xFF)};
}

struct Roles {
  int x = -1, y = -1, z = -1, nx = -1, ny = -1, nz = -1, rgb = -1, intensity = -1, label = -1;
  int ring = -1, azimuth = -1, time = -1;
  double time_scale = 1.0;
  bool time_absolute = false;
};

Roles FindRoles(const std::vector<Field>& fields) {
  Roles r;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    const std::string& n = fields[i].name;
    const int k = static_cast<int>(i);
    if (n == "x")
      r.x = k;
    else if (n == "y")
      r.y = k;
    else if (n == "z")
      r.z = k;
    else if (n == "normal_x")
      r.nx = k;
    else if (n == "normal_y")
      r.ny = k;
    else if (n == "normal_z")
      r.nz = k;
    else if ((n == "rgb" || n == "rgba") && fields[i].size == 4)
      r.rgb = k;
    else if (n == "intensity")
      r.intensity = k;
    else if (n == "label")
      r.label = k;
    else if (n == "ring")
      r.ring = k;
    else if (n == "azimuth")
      r.azimuth = k;
    else if ((n == "t" || n == "time" || n == "timestamp") && r.time < 0) {
      r.time = k;
      r.time_scale = n == "t" && fields[i].type != 'F' ? 1e-9 : 1.0;  // Ouster: uint32 ns
      r.time_absolute = n == "timestamp";
    }
  }
  return r;
}

// Fills the cloud from a per-field accessor: value(field, point) -> pointer to the field's first
// element.
template <typename Access>
void Fill(const Layout& L, const Roles& r, std::size_t n, Access&& at, PcdCloud& out) {
  PointCloud& c = out.cloud;
  c.positions.resize(n);
  const bool normals = r.nx >= 0 && r.ny >= 0 && r.nz >= 0;
  if (normals) c.normals.resize(n);
  if (r.rgb >= 0) c.colors.resize(n);
  if (r.intensity >= 0) out.intensity.resize(n);
  if (r.label >= 0) c.labels.resize(n);
  if (r.ring >= 0) out.ring.resize(n);
  if (r.azimuth >= 0) out.azimuth_deg.resize(n);
  if (r.time >= 0) out.time_s.resize(n);
  auto val = [&](int f, std::size_t i) {
    const Field& fd = L.fields[static_cast<std::size_t>(f)];
    return ReadValue(at(f, i), fd.type, fd.size);
  };
  for (std::size_t i = 0; i < n; ++i) {
    c.positions[i] = {static_cast<float>(val(r.x, i)), static_cast<float>(val(r.y, i)),
                      static_cast<float>(val(r.z, i))};
    if (normals) {
      c.normals[i] = {static_cast<float>(val(r.nx, i)), static_cast<float>(val(r.ny, i)),
                      static_cast<float>(val(r.nz, i))};
    }
    if (r.rgb >= 0) c.colors[i] = Unpack(PackedBits(at(r.rgb, i), 4));
    if (r.intensity >= 0) out.intensity[i] = static_cast<float>(val(r.intensity, i));
    if (r.label >= 0) {
      const double l = val(r.label, i);
      c.labels[i] = static_cast<std::uint8_t>(l < 0 ? 0 : l > 255 ? 255 : l);
    }
    if (r.ring >= 0) {
      const double v = val(r.ring, i);
      out.ring[i] = static_cast<std::uint16_t>(v >= 0 && v <= 65535 ? v : 0);
    }
    if (r.azimuth >= 0) out.azimuth_deg[i] = static_cast<float>(val(r.azimuth, i));
    if (r.time >= 0) out.time_s[i] = val(r.time, i) * r.time_scale;
  }
  if (r.time_absolute && n > 0) {
    double t0 = std::numeric_limits<double>::infinity();
    for (double t : out.time_s)
      if (std::isfinite(t)) t0 = std::min(t0, t);
    if (std::isfinite(t0))
      for (double& t : out.time_s) t -= t0;
  }
}

Status DecodeAscii(std::string_view text, const Layout& L, const Roles& r, PcdCloud& out) {
  const std::size_t n = static_cast<std::size_t>(L.header.points);
  // Every point needs at least one character per value plus separators: refuse before allocating.
  if (text.size() / 2 + 1 < n) {
    return Unexpected(BadPcd(fmt::format(
        "PCD ascii data has {} bytes, too few for POINTS {} (truncated)", text.size(), n)));
  }
  // Parse into one row of raw bytes per point in the binary layout, then reuse the binary path.
  std::vector<std::uint8_t> packed(n * L.point_bytes);
  std::size_t pos = 0;
  std::size_t point = 0;
  std::size_t line_no = 0;
  while (point < n) {
    if (pos >= text.size()) {
      return Unexpected(
          BadPcd(fmt::format("PCD ascii data ends after {} of {} points (truncated)", point, n)));
    }
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = Trim(text.substr(pos, end - pos));
    pos = end + 1;
    ++line_no;
    if (line.empty()) continue;
    const std::vector<std::string_view> tok = SplitWhitespace(line);
    if (tok.size() != L.values_per_point) {
      return Unexpected(BadPcd(fmt::format("PCD ascii point {}: {} values, expected {}", point,
                                           tok.size(), L.values_per_point)));
    }
    std::uint8_t* rec = packed.data() + point * L.point_bytes;
    for (const Field& f : L.fields) {
      for (int k = 0; k < f.count; ++k) {
        const std::string_view s = tok[f.value_index + static_cast<std::size_t>(k)];
        std::uint8_t* dst = rec + f.offset + static_cast<std::size_t>(k * f.size);
        bool ok = false;
        if (f.type == 'F' && f.size == 4) {
          // Parsed as float directly (not via double) so the shortest round-trip text gives back
          // the same bits; this matters for rgb, which PCL writes as the float whose bits are the
          // colour.
          float v = 0;
          ok = ParseNumber(s, v);
          std::memcpy(dst, &v, 4);
        } else if (f.type == 'F') {
          double v = 0;
          ok = ParseNumber(s, v);
          std::memcpy(dst, &v, 8);
        } else if (f.type == 'U') {
          std::uint64_t v = 0;
          ok = ParseNumber(s, v);
          std::memcpy(dst, &v, static_cast<std::size_t>(f.size));  // little-endian: low bytes first
        } else {
          std::int64_t v = 0;
          ok = ParseNumber(s, v);
          std::memcpy(dst, &v, static_cast<std::size_t>(f.size));
        }
        if (!ok) {
          return Unexpected(BadPcd(fmt::format(
              "PCD ascii point {}: field {} value '{}' is not a number", point, f.name, s)));
        }
      }
    }
    ++point;
  }
  Fill(
      L, r, n,
      [&](int f, std::size_t i) {
        return packed.data() + i * L.point_bytes + L.fields[static_cast<std::size_t>(f)].offset;
      },
      out);
  return {};
}

}  // namespace

Expected<PcdHeader> ParsePcdHeader(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(Layout L, ParseLayout(bytes));
  return L.header;
}

Expected<PcdCloud> DecodePcd(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(Layout L, ParseLayout(bytes));
  const Roles r = FindRoles(L.fields);
  if (r.x < 0 || r.y < 0 || r.z < 0) return Unexpected(BadPcd("PCD has no x, y and z fields"));
  PcdCloud out;
  out.width = static_cast<int>(L.header.width);
  out.height = static_cast<int>(L.header.height);
  out.fields = L.header.fields;
  out.viewpoint = L.viewpoint;
  out.encoding = L.header.encoding;
  const std::size_t n = static_cast<std::size_t>(L.header.points);
  const std::span<const std::uint8_t> data = bytes.subspan(L.header.data_offset);
  switch (L.header.encoding) {
    case PcdEncoding::kAscii: {
      TELEMESH_RETURN_IF_ERROR(DecodeAscii(
          std::string_view(reinterpret_cast<const char*>(data.data()), data.size()), L, r, out));
      break;
    }
    case PcdEncoding::kBinary: {
      const std::size_t need = n * L.point_bytes;
      if (data.size() < need) {
        return Unexpected(BadPcd(
            fmt::format("PCD binary data has {} bytes, POINTS {} x {} bytes needs {} (truncated)",
                        data.size(), n, L.point_bytes, need)));
      }
      Fill(
          L, r, n,
          [&](int f, std::size_t i) {
            return data.data() + i * L.point_bytes + L.fields[static_cast<std::size_t>(f)].offset;
          },
          out);
      break;
    }
    case PcdEncoding::kBinaryCompressed: {
      if (data.size() < 8)
        return Unexpected(
            BadPcd("PCD binary_compressed data is shorter than its 8-byte size header"));
      std::uint32_t compressed = 0, uncompressed = 0;
      std::memcpy(&compressed, data.data(), 4);
      std::memcpy(&uncompressed, data.data() + 4, 4);
      const std::size_t need = n * L.point_bytes;
      if (uncompressed != need) {
        return Unexpected(BadPcd(
            fmt::format("PCD binary_compressed: uncompressed size {} != POINTS {} x {} bytes",
                        uncompressed, n, L.point_bytes)));
      }
      if (compressed > data.size() - 8) {
        return Unexpected(BadPcd(fmt::format(
            "PCD binary_compressed: {} compressed bytes announced, {} present (truncated)",
            compressed, data.size() - 8)));
      }
      // LZF expands at most ~88x (a 3-byte back-reference copies up to 264 bytes): refuse sizes
      // beyond that before allocating.
      if (need > static_cast<std::size_t>(compressed) * 90 + 64) {
        return Unexpected(BadPcd(
            fmt::format("PCD binary_compressed: {} bytes cannot expand to {}", compressed, need)));
      }
      std::vector<std::uint8_t> soa(need);
      if (need > 0) {
        const unsigned got =
            lzf_decompress(data.data() + 8, compressed, soa.data(), static_cast<unsigned>(need));
        if (got != need) {
          return Unexpected(BadPcd(fmt::format(
              "PCD binary_compressed: LZF data is corrupt ({} of {} bytes decoded)", got, need)));
        }
      }
      // binary_compressed stores each field for all points, one field after another.
      std::vector<std::size_t> field_start(L.fields.size());
      std::size_t off = 0;
      for (std::size_t f = 0; f < L.fields.size(); ++f) {
        field_start[f] = off;
        off += n * static_cast<std::size_t>(L.fields[f].size) *
               static_cast<std::size_t>(L.fields[f].count);
      }
      Fill(
          L, r, n,
          [&](int f, std::size_t i) {
            const Field& fd = L.fields[static_cast<std::size_t>(f)];
            return soa.data() + field_start[static_cast<std::size_t>(f)] +
                   i * static_cast<std::size_t>(fd.size * fd.count);
          },
          out);
      break;
    }
  }
  return out;
}

Expected<PcdCloud> ReadPcd(const std::filesystem::path& path) {
  return DecodeFile(path, [](std::span<const std::uint8_t> bytes) { return DecodePcd(bytes); });
}

Expected<PcdHeader> ReadPcdHeader(const std::filesystem::path& path) {
  return DecodeFile(path,
                    [](std::span<const std::uint8_t> bytes) { return ParsePcdHeader(bytes); });
}

// ------------------------------------------------------------------------------------------------
// writer

namespace {

struct OutField {
  std::string name;
  char type;
  int size;
};

void PutBytes(std::vector<std::uint8_t>& out, const void* p, std::size_t n) {
  const auto* b = static_cast<const std::uint8_t*>(p);
  out.insert(out.end(), b, b + n);
}

}  // namespace

Expected<std::vector<std::uint8_t>> EncodePcd(const PcdCloud& pcd, PcdEncoding encoding) {
  const PointCloud& c = pcd.cloud;
  const std::size_t n = c.size();
  if (pcd.width < 0 || pcd.height < 1 ||
      static_cast<std::size_t>(pcd.width) * static_cast<std::size_t>(pcd.height) != n) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("PCD width {} x height {} != {} points", pcd.width, pcd.height, n));
  }
  auto sized = [n](std::size_t s, const char* what) -> Status {
    if (s != 0 && s != n) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("PCD: {} has {} entries for {} points", what, s, n));
    }
    return {};
  };
  TELEMESH_RETURN_IF_ERROR(sized(c.normals.size(), "normals"));
  TELEMESH_RETURN_IF_ERROR(sized(c.colors.size(), "colors"));
  TELEMESH_RETURN_IF_ERROR(sized(c.labels.size(), "labels"));
  TELEMESH_RETURN_IF_ERROR(sized(pcd.intensity.size(), "intensity"));
  std::vector<OutField> f = {{"x", 'F', 4}, {"y", 'F', 4}, {"z", 'F', 4}};
  if (!c.normals.empty())
    f.insert(f.end(), {{"normal_x", 'F', 4}, {"normal_y", 'F', 4}, {"normal_z", 'F', 4}});
  if (!c.colors.empty()) f.push_back({"rgb", 'F', 4});
  if (!pcd.intensity.empty()) f.push_back({"intensity", 'F', 4});
  if (!c.labels.empty()) f.push_back({"label", 'U', 1});

  std::string names, sizes, types, counts;
  for (const OutField& o : f) {
    names += " " + o.name;
    sizes += fmt::format(" {}", o.size);
    types += fmt::format(" {}", o.type);
    counts += " 1";
  }
  const Eigen::Quaterniond q = pcd.viewpoint.Quaternion();
  const char* data = encoding == PcdEncoding::kAscii    ? "ascii"
                     : encoding == PcdEncoding::kBinary ? "binary"
                                                        : "binary_compressed";
  const std::string header = fmt::format(
      "# .PCD v0.7 - Point Cloud Data file format (written by telemesh)\nVERSION "
      "0.7\nFIELDS{}\nSIZE{}\nTYPE{}\nCOUNT{}\n"
      "WIDTH {}\nHEIGHT {}\nVIEWPOINT {} {} {} {} {} {} {}\nPOINTS {}\nDATA {}\n",
      names, sizes, types, counts, pcd.width, pcd.height, pcd.viewpoint.t.x(), pcd.viewpoint.t.y(),
      pcd.viewpoint.t.z(), q.w(), q.x(), q.y(), q.z(), n, data);
  std::vector<std::uint8_t> out(header.begin(), header.end());

  auto rgb_bits = [&](std::size_t i) {
    const Rgb8 k = c.colors[i];
    return (std::uint32_t{k.r} << 16) | (std::uint32_t{k.g} << 8) | k.b;
  };
  // One field's raw bytes for point i.
  auto put_field = [&](std::vector<std::uint8_t>& o, const OutField& fd, std::size_t i) {
    const std::string& nm = fd.name;
    float v = 0;
    if (nm == "x")
      v = c.positions[i].x();
    else if (nm == "y")
      v = c.positions[i].y();
    else if (nm == "z")
      v = c.positions[i].z();
    else if (nm == "normal_x")
      v = c.normals[i].x();
    else if (nm == "normal_y")
      v = c.normals[i].y();
    else if (nm == "normal_z")
      v = c.normals[i].z();
    else if (nm == "rgb") {
      const std::uint32_t b = rgb_bits(i);
      PutBytes(o, &b, 4);
      return;
    } else if (nm == "intensity")
      v = pcd.intensity[i];
    else if (nm == "label") {
      o.push_back(c.labels[i]);
      return;
    }
    PutBytes(o, &v, 4);
  };

  if (encoding == PcdEncoding::kAscii) {
    std::string text;
    text.reserve(n * f.size() * 12);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t k = 0; k < f.size(); ++k) {
        if (k) text += ' ';
        std::vector<std::uint8_t> b;
        put_field(b, f[k], i);
        if (f[k].name == "label") {
          text += fmt::format("{}", b[0]);
        } else if (f[k].name == "rgb") {
          // PCL writes packed rgb in ascii as the float with those bits (alpha 0, so never NaN or
          // infinite); the shortest round-trip form keeps them exact.
          float v;
          std::memcpy(&v, b.data(), 4);
          text += fmt::format("{}", v);
        } else {
          float v;
          std::memcpy(&v, b.data(), 4);
          text += std::isnan(v) ? std::string("nan")
                                : fmt::format("{}", v);  // shortest round-trip form
        }
      }
      text += '\n';
    }
    out.insert(out.end(), text.begin(), text.end());
    return out;
  }
  if (encoding == PcdEncoding::kBinary) {
    out.reserve(out.size() + n * f.size() * 4);
    for (std::size_t i = 0; i < n; ++i)
      for (const OutField& fd : f) put_field(out, fd, i);
    return out;
  }
  std::vector<std::uint8_t> soa;
  for (const OutField& fd : f)
    for (std::size_t i = 0; i < n; ++i) put_field(soa, fd, i);
  if (soa.size() > std::numeric_limits<std::uint32_t>::max() / 2) {
    return MakeError(ErrorCode::kOutOfRange, "PCD binary_compressed: cloud larger than 2 GiB");
  }
  std::vector<std::uint8_t> packed(soa.size() + soa.size() / 16 + 64);
  unsigned got = soa.empty() ? 0
                             : lzf_compress(soa.data(), static_cast<unsigned>(soa.size()),
                                            packed.data(), static_cast<unsigned>(packed.size()));
  if (got == 0 && !soa.empty())
    return MakeError(ErrorCode::kInternal, "PCD binary_compressed: LZF compression failed");
  const std::uint32_t sizes2[2] = {got, static_cast<std::uint32_t>(soa.size())};
  PutBytes(out, sizes2, 8);
  out.insert(out.end(), packed.begin(), packed.begin() + got);
  return out;
}

Status WritePcd(const std::filesystem::path& path, const PcdCloud& cloud, PcdEncoding encoding) {
  auto bytes = EncodePcd(cloud, encoding);
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

PcdCloud ToPcd(const PointCloud& cloud) {
  PcdCloud p;
  p.cloud = cloud;
  p.width = static_cast<int>(cloud.size());
  p.height = 1;
  return p;
}

PointCloud DropNonFinite(const PointCloud& c) {
  PointCloud out;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (!c.positions[i].allFinite()) continue;
    out.positions.push_back(c.positions[i]);
    if (!c.normals.empty()) out.normals.push_back(c.normals[i]);
    if (!c.colors.empty()) out.colors.push_back(c.colors[i]);
    if (!c.labels.empty()) out.labels.push_back(c.labels[i]);
  }
  return out;
}

}  // namespace telemesh::io
