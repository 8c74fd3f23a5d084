// Netpbm PGM (P5 binary, P2 plain) and PPM (P6) as the Netpbm specification describes them: a
// magic number, width, height and maxval as decimal numbers separated by whitespace, where '#'
// starts a comment that runs to the end of the line; then one whitespace character and the raster.
// Binary samples take one byte when maxval < 256 and two bytes, most significant first, otherwise.
#include <cstring>
#include <string>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace pnm {
namespace {

constexpr int kMaxSide = 65535;

bool IsSpace(std::uint8_t c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

struct Cursor {
  std::span<const std::uint8_t> bytes;
  std::size_t pos = 0;

  void SkipSpaceAndComments() {
    while (pos < bytes.size()) {
      if (IsSpace(bytes[pos])) {
        ++pos;
      } else if (bytes[pos] == '#') {
        while (pos < bytes.size() && bytes[pos] != '\n' && bytes[pos] != '\r') ++pos;
      } else {
        break;
      }
    }
  }
  // A decimal number of at most 9 digits (the caller checks the range).
  bool Number(std::int64_t& v, bool comments) {
    if (comments) {
      SkipSpaceAndComments();
    } else {
      while (pos < bytes.size() && IsSpace(bytes[pos])) ++pos;
    }
    std::size_t digits = 0;
    v = 0;
    while (pos < bytes.size() && bytes[pos] >= '0' && bytes[pos] <= '9') {
      if (++digits > 9) return false;
      v = v * 10 + (bytes[pos] - '0');
      ++pos;
    }
    return digits > 0;
  }
};

struct Header {
  char kind = 0;  // '2', '5' or '6'
  int width = 0, height = 0, maxval = 0;
  std::size_t raster = 0;  // offset of the first sample
};

Expected<Header> ReadHeader(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < 2 || bytes[0] != 'P' ||
      (bytes[1] != '2' && bytes[1] != '5' && bytes[1] != '6')) {
    return MakeError(ErrorCode::kCorrupt,
                     "not a binary PGM, plain PGM or binary PPM file (no P5, P2 or P6 magic)");
  }
  Header h;
  h.kind = static_cast<char>(bytes[1]);
  Cursor c{bytes, 2};
  if (c.pos >= bytes.size() || (!IsSpace(bytes[c.pos]) && bytes[c.pos] != '#'))
    return MakeError(ErrorCode::kCorrupt, "Netpbm magic number is not followed by whitespace");
  const char* names[3] = {"width", "height", "maxval"};
  std::int64_t v[3] = {0, 0, 0};
  for (int i = 0; i < 3; ++i) {
    if (!c.Number(v[i], true)) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("Netpbm header: {} is missing or not a number of at most 9 "
                                   "digits (at byte {})",
                                   names[i], c.pos));
    }
  }
  if (v[0] < 1 || v[0] > kMaxSide || v[1] < 1 || v[1] > kMaxSide || v[0] * v[1] > kMaxImagePixels) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("Netpbm width x height {} x {} is not a usable size (1-{} per "
                                 "side, at most 2^28 pixels)",
                                 v[0], v[1], kMaxSide));
  }
  if (v[2] < 1 || v[2] > 65535) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("Netpbm maxval {} is not in 1-65535", v[2]));
  }
  // Exactly one whitespace character ends the header (binary samples may look like whitespace).
  if (c.pos >= bytes.size() || !IsSpace(bytes[c.pos])) {
    return MakeError(ErrorCode::kCorrupt, "Netpbm maxval is not followed by whitespace");
  }
  h.width = static_cast<int>(v[0]);
  h.height = static_cast<int>(v[1]);
  h.maxval = static_cast<int>(v[2]);
  h.raster = c.pos + 1;
  return h;
}

Status NeedBytes(const Header& h, std::size_t have, int channels) {
  const std::uint64_t need = std::uint64_t(h.width) * std::uint64_t(h.height) *
                             std::uint64_t(channels) * (h.maxval < 256 ? 1 : 2);
  if (have < need) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("Netpbm raster is truncated: {} x {} samples need {} bytes, the "
                                 "file has {} after the header",
                                 h.width, h.height, need, have));
  }
  return {};
}

Error AboveMaxval(int x, int y, std::int64_t value, int maxval) {
  return Error{ErrorCode::kCorrupt,
               fmt::format("Netpbm pixel ({}, {}) is {}, above maxval {}", x, y, value, maxval)};
}

}  // namespace
}  // namespace pnm

Status DecodePgm16Into(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out) {
  TELEMESH_ASSIGN_OR_RETURN(pnm::Header h, pnm::ReadHeader(bytes));
  if (h.kind == '6') {
    return MakeError(ErrorCode::kUnsupported,
                     "a PPM (P6) colour image is not depth: depth needs a PGM (P5 or P2)");
  }
  if (h.maxval < 256) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("PGM maxval {}: an 8-bit PGM cannot hold depth (maxval 256-65535 "
                                 "is read)",
                                 h.maxval));
  }
  if (h.kind == '5') {
    const std::span<const std::uint8_t> raster = bytes.subspan(h.raster);
    TELEMESH_RETURN_IF_ERROR(pnm::NeedBytes(h, raster.size(), 1));
    out.Resize(h.width, h.height);
    const std::uint8_t* src = raster.data();
    for (int y = 0; y < h.height; ++y) {
      std::uint16_t* row = &out(0, y);
      for (int x = 0; x < h.width; ++x, src += 2) {
        const auto v = static_cast<std::uint16_t>((src[0] << 8) | src[1]);
        if (v > h.maxval) return Unexpected(pnm::AboveMaxval(x, y, v, h.maxval));
        row[x] = v;
      }
    }
    return {};
  }
  // P2: the samples are decimal numbers separated by whitespace, so at least two bytes each (the
  // last one, one): a header asking for more pixels than that is refused before allocating them.
  const std::uint64_t samples = std::uint64_t(h.width) * std::uint64_t(h.height);
  if (bytes.size() - h.raster < 2 * samples - 1) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("plain PGM is truncated: {} x {} samples need at least {} bytes, "
                                 "the file has {} after the header",
                                 h.width, h.height, 2 * samples - 1, bytes.size() - h.raster));
  }
  out.Resize(h.width, h.height);
  pnm::Cursor c{bytes, h.raster};
  for (int y = 0; y < h.height; ++y) {
    for (int x = 0; x < h.width; ++x) {
      std::int64_t v = 0;
      if (!c.Number(v, false)) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("plain PGM pixel ({}, {}) is missing or not a number (at "
                                     "byte {})",
                                     x, y, c.pos));
      }
      if (v > h.maxval) return Unexpected(pnm::AboveMaxval(x, y, v, h.maxval));
      out(x, y) = static_cast<std::uint16_t>(v);
    }
  }
  return {};
}

Expected<Image<std::uint16_t>> DecodePgm16(std::span<const std::uint8_t> bytes) {
  Image<std::uint16_t> out;
  TELEMESH_RETURN_IF_ERROR(DecodePgm16Into(bytes, out));
  return out;
}

Status DecodePpmRgbInto(std::span<const std::uint8_t> bytes, ColorImage& out) {
  TELEMESH_ASSIGN_OR_RETURN(pnm::Header h, pnm::ReadHeader(bytes));
  if (h.kind != '6') {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("P{} is a gray PGM: colour needs a PPM (P6)", h.kind));
  }
  const std::span<const std::uint8_t> raster = bytes.subspan(h.raster);
  TELEMESH_RETURN_IF_ERROR(pnm::NeedBytes(h, raster.size(), 3));
  out.Resize(h.width, h.height);
  const std::uint8_t* src = raster.data();
  const bool wide = h.maxval >= 256;
  const std::uint32_t maxval = static_cast<std::uint32_t>(h.maxval);
  for (int y = 0; y < h.height; ++y) {
    for (int x = 0; x < h.width; ++x) {
      std::uint8_t rgb[3];
      for (int k = 0; k < 3; ++k) {
        std::uint32_t v = src[0];
        if (wide) v = (v << 8) | src[1];
        src += wide ? 2 : 1;
        if (v > maxval) return Unexpected(pnm::AboveMaxval(x, y, v, h.maxval));
        // Scaled to 0-255, rounded to nearest.
        rgb[k] = static_cast<std::uint8_t>(maxval == 255 ? v : (v * 255 + maxval / 2) / maxval);
      }
      out(x, y) = {rgb[0], rgb[1], rgb[2]};
    }
  }
  return {};
}

Expected<ColorImage> DecodePpmRgb(std::span<const std::uint8_t> bytes) {
  ColorImage out;
  TELEMESH_RETURN_IF_ERROR(DecodePpmRgbInto(bytes, out));
  return out;
}

Expected<std::vector<std::uint8_t>> EncodePgm(ImageView<const std::uint16_t> image, int maxval,
                                              bool plain) {
  if (image.empty())
    return MakeError(ErrorCode::kInvalidArgument, "cannot encode an empty image as PGM");
  if (maxval < 256 || maxval > 65535) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("PGM depth maxval {} is not in 256-65535", maxval));
  }
  const std::string header =
      fmt::format("P{}\n{} {}\n{}\n", plain ? 2 : 5, image.width(), image.height(), maxval);
  std::vector<std::uint8_t> out(header.begin(), header.end());
  if (!plain)
    out.reserve(out.size() + image.width() * static_cast<std::size_t>(image.height()) * 2);
  for (int y = 0; y < image.height(); ++y) {
    std::string line;
    for (int x = 0; x < image.width(); ++x) {
      const std::uint16_t v = image(x, y);
      if (v > maxval) {
        return MakeError(
            ErrorCode::kInvalidArgument,
            fmt::format("pixel ({}, {}) is {}, above the PGM maxval {}", x, y, v, maxval));
      }
      if (plain) {
        // The specification asks for lines of at most 70 characters.
        const std::string s = fmt::format("{}", v);
        if (!line.empty() && line.size() + 1 + s.size() > 70) {
          out.insert(out.end(), line.begin(), line.end());
          out.push_back('\n');
          line.clear();
        }
        if (!line.empty()) line += ' ';
        line += s;
      } else {
        out.push_back(static_cast<std::uint8_t>(v >> 8));
        out.push_back(static_cast<std::uint8_t>(v & 0xFF));
      }
    }
    if (plain) {
      out.insert(out.end(), line.begin(), line.end());
      out.push_back('\n');
    }
  }
  return out;
}

Expected<std::vector<std::uint8_t>> EncodePpm(ImageView<const Rgb8> image) {
  if (image.empty())
    return MakeError(ErrorCode::kInvalidArgument, "cannot encode an empty image as PPM");
  const std::string header = fmt::format("P6\n{} {}\n255\n", image.width(), image.height());
  std::vector<std::uint8_t> out(header.begin(), header.end());
  for (int y = 0; y < image.height(); ++y) {
    const auto row = image.Row(y);
    const auto* p = reinterpret_cast<const std::uint8_t*>(row.data());
    out.insert(out.end(), p, p + row.size() * 3);
  }
  return out;
}

}  // namespace telemesh::io
