// TIFF through libtiff, entirely in memory (TIFFClientOpenExt on a byte span). libtiff's messages
// go to per-handle handlers (TIFFOpenOptions, libtiff >= 4.5) that collect them for the Error:
// nothing is printed and no process-wide handler is touched, so decoders on several threads do not
// mix their messages. Every tag that decides a buffer size is checked before the first strip is
// read.
#include <tiffio.h>

#include <algorithm>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <string>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace tiff {
namespace {

constexpr std::uint32_t kMaxSide = 65535;

// What libtiff reads from or writes to, and what it said.
struct MemFile {
  std::span<const std::uint8_t> in;          // reading
  std::vector<std::uint8_t>* out = nullptr;  // writing
  std::uint64_t pos = 0;
  std::string errors;    // every error, "; "-separated
  std::string warnings;  // kept for the message when the read fails without an error
};

std::uint64_t FileSize(const MemFile& f) { return f.out ? f.out->size() : f.in.size(); }

void Append(std::string& to, const char* module, const char* format, va_list ap) {
  if (to.size() > 600) return;  // a corrupt file can make libtiff repeat itself per row
  char text[256];
  std::vsnprintf(text, sizeof text, format, ap);
  std::string line = module && *module ? fmt::format("{}: {}", module, text) : std::string(text);
  if (to == line || to.ends_with("; " + line)) return;  // said already
  if (!to.empty()) to += "; ";
  to += line;
}

int OnError(TIFF*, void* user, const char* module, const char* format, va_list ap) {
  Append(static_cast<MemFile*>(user)->errors, module, format, ap);
  return 1;  // handled: libtiff calls no global handler
}
int OnWarning(TIFF*, void* user, const char* module, const char* format, va_list ap) {
  Append(static_cast<MemFile*>(user)->warnings, module, format, ap);
  return 1;
}

tmsize_t ReadProc(thandle_t h, void* buf, tmsize_t n) {
  auto* f = static_cast<MemFile*>(h);
  if (n < 0 || f->out) return -1;
  const std::uint64_t avail = f->pos < f->in.size() ? f->in.size() - f->pos : 0;
  const auto k =
      static_cast<std::size_t>(std::min<std::uint64_t>(avail, static_cast<std::uint64_t>(n)));
  if (k > 0) std::memcpy(buf, f->in.data() + f->pos, k);
  f->pos += k;
  return static_cast<tmsize_t>(k);
}

tmsize_t WriteProc(thandle_t h, void* buf, tmsize_t n) {
  auto* f = static_cast<MemFile*>(h);
  if (n < 0 || !f->out) return -1;
  const std::uint64_t end = f->pos + static_cast<std::uint64_t>(n);
  if (end > (std::uint64_t{1} << 32)) return -1;  // classic TIFF offsets are 32-bit
  if (f->out->size() < end) f->out->resize(static_cast<std::size_t>(end));
  if (n > 0) std::memcpy(f->out->data() + f->pos, buf, static_cast<std::size_t>(n));
  f->pos = end;
  return n;
}

toff_t SeekProc(thandle_t h, toff_t off, int whence) {
  auto* f = static_cast<MemFile*>(h);
  // Offsets are unsigned; a negative SEEK_CUR/SEEK_END offset wraps around, as libtiff intends.
  std::uint64_t base = 0;
  if (whence == SEEK_CUR) base = f->pos;
  if (whence == SEEK_END) base = FileSize(*f);
  const std::uint64_t to = base + off;
  if (to > (std::uint64_t{1} << 40)) return static_cast<toff_t>(-1);
  f->pos = to;
  return to;
}

int CloseProc(thandle_t) { return 0; }
toff_t SizeProc(thandle_t h) { return FileSize(*static_cast<MemFile*>(h)); }
int MapProc(thandle_t, void**, toff_t*) { return 0; }  // no mapping: every read is bounded above
void UnmapProc(thandle_t, void*, toff_t) {}

TIFF* Open(MemFile& f, const char* mode) {
  TIFFOpenOptions* opts = TIFFOpenOptionsAlloc();
  if (!opts) return nullptr;
  TIFFOpenOptionsSetErrorHandlerExtR(opts, OnError, &f);
  TIFFOpenOptionsSetWarningHandlerExtR(opts, OnWarning, &f);
  // libtiff's own buffers (strip arrays, codec state); the pixels are allocated by telemesh.
  TIFFOpenOptionsSetMaxSingleMemAlloc(opts, tmsize_t{1} << 30);
  TIFF* t = TIFFClientOpenExt("file", mode, &f, ReadProc, WriteProc, SeekProc, CloseProc, SizeProc,
                              MapProc, UnmapProc, opts);
  TIFFOpenOptionsFree(opts);
  return t;
}

std::string Said(const MemFile& f) {
  if (!f.errors.empty()) return f.errors;
  if (!f.warnings.empty()) return f.warnings;
  return "no reason given";
}

const char* CompressionName(std::uint16_t c) {
  switch (c) {
    case COMPRESSION_NONE:
      return "uncompressed";
    case COMPRESSION_LZW:
      return "LZW";
    case COMPRESSION_ADOBE_DEFLATE:
    case COMPRESSION_DEFLATE:
      return "Deflate";
    case COMPRESSION_PACKBITS:
      return "PackBits";
    case COMPRESSION_JPEG:
    case COMPRESSION_OJPEG:
      return "JPEG";
    case COMPRESSION_CCITTRLE:
    case COMPRESSION_CCITTFAX3:
    case COMPRESSION_CCITTFAX4:
      return "CCITT fax";
    case COMPRESSION_LZMA:
      return "LZMA";
    case COMPRESSION_ZSTD:
      return "ZSTD";
    case COMPRESSION_WEBP:
      return "WebP";
    default:
      return "unknown";
  }
}

const char* PhotometricName(std::uint16_t p) {
  switch (p) {
    case PHOTOMETRIC_MINISWHITE:
      return "min-is-white";
    case PHOTOMETRIC_MINISBLACK:
      return "min-is-black";
    case PHOTOMETRIC_RGB:
      return "RGB";
    case PHOTOMETRIC_PALETTE:
      return "palette";
    case PHOTOMETRIC_MASK:
      return "mask";
    case PHOTOMETRIC_SEPARATED:
      return "CMYK";
    case PHOTOMETRIC_YCBCR:
      return "YCbCr";
    case PHOTOMETRIC_CIELAB:
      return "CIE L*a*b*";
    default:
      return "unknown";
  }
}

enum class Want { kGray16, kRgb8 };

// The first image's layout, checked against what the caller wants.
struct Layout {
  std::uint32_t width = 0, height = 0;
  std::uint16_t samples = 1, bits = 1;
  bool flip = false;  // Orientation 4: rows stored bottom to top
  bool tiled = false;
  std::uint32_t tile_w = 0, tile_h = 0, rows_per_strip = 0;
  std::uint64_t chunk_bytes = 0;  // one decoded strip or tile
};

Status Fail(ErrorCode code, std::string message) { return MakeError(code, std::move(message)); }

Expected<Layout> ReadLayout(TIFF* t, const MemFile& f, Want want) {
  Layout l;
  if (!TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &l.width) ||
      !TIFFGetField(t, TIFFTAG_IMAGELENGTH, &l.height)) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("TIFF has no ImageWidth/ImageLength ({})", Said(f)));
  }
  if (l.width == 0 || l.height == 0 || l.width > kMaxSide || l.height > kMaxSide ||
      std::int64_t{l.width} * l.height > kMaxImagePixels) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("TIFF ImageWidth x ImageLength {} x {} is not a usable size "
                                 "(1-{} per side, at most 2^28 pixels)",
                                 l.width, l.height, kMaxSide));
  }
  std::uint16_t format = SAMPLEFORMAT_UINT, planar = PLANARCONFIG_CONTIG,
                compression = COMPRESSION_NONE, orientation = ORIENTATION_TOPLEFT, photometric = 0;
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &l.samples);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &l.bits);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &format);
  TIFFGetFieldDefaulted(t, TIFFTAG_PLANARCONFIG, &planar);
  TIFFGetFieldDefaulted(t, TIFFTAG_COMPRESSION, &compression);
  TIFFGetFieldDefaulted(t, TIFFTAG_ORIENTATION, &orientation);
  if (!TIFFGetField(t, TIFFTAG_PHOTOMETRIC, &photometric))
    photometric = l.samples >= 3 ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK;

  if (compression != COMPRESSION_NONE && compression != COMPRESSION_LZW &&
      compression != COMPRESSION_ADOBE_DEFLATE && compression != COMPRESSION_DEFLATE &&
      compression != COMPRESSION_PACKBITS) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("TIFF Compression {} ({}) is not supported (uncompressed, LZW, "
                                 "Deflate and PackBits are)",
                                 compression, CompressionName(compression)));
  }
  if (!TIFFIsCODECConfigured(compression)) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("TIFF Compression {} ({}): this libtiff has no codec for it",
                                 compression, CompressionName(compression)));
  }
  if (format != SAMPLEFORMAT_UINT) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("TIFF SampleFormat {} ({}) is not supported (unsigned integers "
                                 "are)",
                                 format,
                                 format == SAMPLEFORMAT_IEEEFP ? "floating point"
                                 : format == SAMPLEFORMAT_INT  ? "signed integer"
                                                               : "other"));
  }
  if (orientation != ORIENTATION_TOPLEFT && orientation != ORIENTATION_BOTLEFT) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("TIFF Orientation {} is not supported (1, top-left, and 4, "
                                 "bottom-left, are)",
                                 orientation));
  }
  l.flip = orientation == ORIENTATION_BOTLEFT;
  if (want == Want::kGray16) {
    if (l.samples != 1) {
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("TIFF SamplesPerPixel {} ({}): depth needs one sample per "
                                   "pixel",
                                   l.samples, PhotometricName(photometric)));
    }
    if (l.bits != 16) {
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("TIFF BitsPerSample {}: depth needs 16-bit samples", l.bits));
    }
    if (photometric != PHOTOMETRIC_MINISBLACK) {
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("TIFF Photometric {} ({}): depth needs min-is-black gray",
                                   photometric, PhotometricName(photometric)));
    }
  } else {
    const bool gray = l.samples == 1 && photometric == PHOTOMETRIC_MINISBLACK;
    const bool rgb = (l.samples == 3 || l.samples == 4) && photometric == PHOTOMETRIC_RGB;
    if (!gray && !rgb) {
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("TIFF Photometric {} ({}) with SamplesPerPixel {} is not a "
                                   "colour image telemesh reads (RGB, RGBA or gray)",
                                   photometric, PhotometricName(photometric), l.samples));
    }
    if (l.bits != 8) {
      return MakeError(
          ErrorCode::kUnsupported,
          fmt::format("TIFF BitsPerSample {}: colour images need 8-bit samples", l.bits));
    }
  }
  if (l.samples > 1 && planar != PLANARCONFIG_CONTIG) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("TIFF PlanarConfiguration {} (separate planes) is not supported "
                                 "(1, interleaved samples, is)",
                                 planar));
  }
  const std::uint64_t pixel_bytes = std::uint64_t{l.samples} * (l.bits / 8);
  const std::uint64_t image_bytes = pixel_bytes * l.width * l.height;
  l.tiled = TIFFIsTiled(t) != 0;
  if (l.tiled) {
    if (!TIFFGetField(t, TIFFTAG_TILEWIDTH, &l.tile_w) ||
        !TIFFGetField(t, TIFFTAG_TILELENGTH, &l.tile_h) || l.tile_w == 0 || l.tile_h == 0) {
      return MakeError(ErrorCode::kCorrupt, "TIFF is tiled but TileWidth or TileLength is 0");
    }
    l.chunk_bytes = pixel_bytes * l.tile_w * l.tile_h;
    // A tile may overhang the image (256 x 256 tiles on a small image), but not absurdly.
    if (l.chunk_bytes > std::max<std::uint64_t>(4 * image_bytes, 4u << 20)) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("TIFF TileWidth x TileLength {} x {} is too large for a {} x {} "
                                   "image",
                                   l.tile_w, l.tile_h, l.width, l.height));
    }
    if (static_cast<std::uint64_t>(TIFFTileSize64(t)) != l.chunk_bytes) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("TIFF tile size {} bytes, expected {}",
                                                        TIFFTileSize64(t), l.chunk_bytes));
    }
  } else {
    TIFFGetFieldDefaulted(t, TIFFTAG_ROWSPERSTRIP, &l.rows_per_strip);
    if (l.rows_per_strip == 0) {
      return MakeError(ErrorCode::kCorrupt, "TIFF RowsPerStrip is 0");
    }
    l.rows_per_strip = std::min(l.rows_per_strip, l.height);
    l.chunk_bytes = pixel_bytes * l.width * l.rows_per_strip;
    const std::uint64_t strips = (l.height + l.rows_per_strip - 1) / l.rows_per_strip;
    if (TIFFNumberOfStrips(t) < strips) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("TIFF has {} strips, but RowsPerStrip {} needs {}",
                                   TIFFNumberOfStrips(t), l.rows_per_strip, strips));
    }
  }
  if (compression != COMPRESSION_NONE) {
    // No codec here expands by much more than 1000:1 (Deflate at most 1032:1, LZW about 1400:1 on
    // constant data, PackBits 64:1): pixels the stored bytes cannot hold are refused before the
    // image is allocated.
    std::uint64_t stored = 0;
    const std::uint32_t chunks = TIFFNumberOfStrips(t);  // strips, or tiles
    for (std::uint32_t i = 0; i < chunks && stored * 4096 < image_bytes; ++i)
      stored += TIFFGetStrileByteCount(t, i);
    if (image_bytes > stored * 4096 + (1u << 20)) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("TIFF is truncated: its {} compressed bytes cannot hold {} x {} "
                                   "pixels ({} bytes)",
                                   stored, l.width, l.height, image_bytes));
    }
  }
  // Uncompressed pixels must be in the file: refuse before allocating the image.
  if (compression == COMPRESSION_NONE && image_bytes > f.in.size()) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("TIFF is truncated: {} x {} uncompressed pixels need {} bytes, "
                                 "the file has {}",
                                 l.width, l.height, image_bytes, f.in.size()));
  }
  return l;
}

// Decodes every strip or tile and hands each image row piece to `put(row, x0, bytes, n_pixels)`.
template <typename Put>
Status ReadPixels(TIFF* t, const MemFile& f, const Layout& l, Put put) {
  std::vector<std::uint8_t> chunk(static_cast<std::size_t>(l.chunk_bytes));
  const std::size_t pixel_bytes = std::size_t{l.samples} * (l.bits / 8);
  if (l.tiled) {
    for (std::uint32_t ty = 0; ty < l.height; ty += l.tile_h) {
      for (std::uint32_t tx = 0; tx < l.width; tx += l.tile_w) {
        const std::uint32_t index = TIFFComputeTile(t, tx, ty, 0, 0);
        const tmsize_t got =
            TIFFReadEncodedTile(t, index, chunk.data(), static_cast<tmsize_t>(chunk.size()));
        if (got != static_cast<tmsize_t>(chunk.size())) {
          return Fail(ErrorCode::kCorrupt,
                      fmt::format("TIFF tile {} (at {}, {}) is corrupt or truncated: {}", index, tx,
                                  ty, Said(f)));
        }
        const std::uint32_t n = std::min(l.tile_w, l.width - tx);
        for (std::uint32_t y = ty; y < std::min(ty + l.tile_h, l.height); ++y) {
          put(y, tx, chunk.data() + std::size_t{y - ty} * l.tile_w * pixel_bytes, n);
        }
      }
    }
    return {};
  }
  for (std::uint32_t y0 = 0, strip = 0; y0 < l.height; y0 += l.rows_per_strip, ++strip) {
    const std::uint32_t rows = std::min(l.rows_per_strip, l.height - y0);
    const auto want = static_cast<tmsize_t>(std::size_t{rows} * l.width * pixel_bytes);
    const tmsize_t got = TIFFReadEncodedStrip(t, strip, chunk.data(), want);
    if (got != want) {
      return Fail(ErrorCode::kCorrupt,
                  fmt::format("TIFF strip {} (rows {}-{}) is corrupt or truncated: {}", strip, y0,
                              y0 + rows - 1, Said(f)));
    }
    for (std::uint32_t r = 0; r < rows; ++r)
      put(y0 + r, 0, chunk.data() + std::size_t{r} * l.width * pixel_bytes, l.width);
  }
  return {};
}

struct Closer {
  TIFF* t;
  ~Closer() {
    if (t) TIFFClose(t);
  }
};

// ImageWidth and ImageLength straight from the first directory of a classic TIFF, so that an
// absurd size is named before libtiff refuses it with a generic message (as png.cpp does for IHDR).
// Absent, or not one SHORT/LONG: -1.
void PeekSize(std::span<const std::uint8_t> b, std::int64_t& width, std::int64_t& height) {
  width = height = -1;
  if (b.size() < 8) return;
  const bool le = b[0] == 'I';
  auto u16 = [&](std::size_t o) -> std::uint32_t {
    return le ? b[o] | (b[o + 1] << 8) : (b[o] << 8) | b[o + 1];
  };
  auto u32 = [&](std::size_t o) -> std::uint32_t {
    return le ? u16(o) | (u16(o + 2) << 16) : (u16(o) << 16) | u16(o + 2);
  };
  if (u16(2) != 42) return;  // BigTIFF: libtiff's checks only
  const std::uint64_t ifd = u32(4);
  if (ifd + 2 > b.size()) return;
  const std::uint32_t n = u16(static_cast<std::size_t>(ifd));
  for (std::uint32_t i = 0; i < n; ++i) {
    const std::uint64_t e = ifd + 2 + 12 * std::uint64_t{i};
    if (e + 12 > b.size()) return;
    const auto o = static_cast<std::size_t>(e);
    const std::uint32_t tag = u16(o), type = u16(o + 2);
    if ((tag != TIFFTAG_IMAGEWIDTH && tag != TIFFTAG_IMAGELENGTH) || u32(o + 4) != 1) continue;
    if (type != TIFF_SHORT && type != TIFF_LONG) continue;
    const std::int64_t v = type == TIFF_SHORT ? u16(o + 8) : u32(o + 8);
    (tag == TIFFTAG_IMAGEWIDTH ? width : height) = v;
  }
}

Expected<Layout> OpenForRead(std::span<const std::uint8_t> bytes, MemFile& f, TIFF*& t, Want want) {
  const bool le = bytes.size() >= 4 && bytes[0] == 'I' && bytes[1] == 'I' &&
                  (bytes[2] == 42 || bytes[2] == 43) && bytes[3] == 0;
  const bool be = bytes.size() >= 4 && bytes[0] == 'M' && bytes[1] == 'M' && bytes[2] == 0 &&
                  (bytes[3] == 42 || bytes[3] == 43);
  if (!le && !be) return MakeError(ErrorCode::kCorrupt, "not a TIFF file (bad signature)");
  std::int64_t w = -1, h = -1;
  PeekSize(bytes, w, h);
  if (w == 0 || h == 0 || w > kMaxSide || h > kMaxSide) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("TIFF ImageWidth x ImageLength {} x {} is not a usable size "
                                 "(1-{} per side)",
                                 w, h, kMaxSide));
  }
  t = Open(f, "r");
  if (!t) return MakeError(ErrorCode::kCorrupt, fmt::format("bad TIFF header: {}", Said(f)));
  return ReadLayout(t, f, want);
}

}  // namespace
}  // namespace tiff

Status DecodeTiffGray16Into(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out) {
  tiff::MemFile f;
  f.in = bytes;
  TIFF* t = nullptr;
  auto layout = tiff::OpenForRead(bytes, f, t, tiff::Want::kGray16);
  tiff::Closer close{t};
  if (!layout) return Unexpected(layout.error());
  const tiff::Layout& l = *layout;
  out.Resize(static_cast<int>(l.width), static_cast<int>(l.height));
  // libtiff has already swapped 16-bit samples to native order (its post-decode step).
  return tiff::ReadPixels(
      t, f, l, [&](std::uint32_t y, std::uint32_t x0, const std::uint8_t* src, std::uint32_t n) {
        const int row = static_cast<int>(l.flip ? l.height - 1 - y : y);
        std::memcpy(&out(static_cast<int>(x0), row), src, std::size_t{n} * 2);
      });
}

Expected<Image<std::uint16_t>> DecodeTiffGray16(std::span<const std::uint8_t> bytes) {
  Image<std::uint16_t> out;
  TELEMESH_RETURN_IF_ERROR(DecodeTiffGray16Into(bytes, out));
  return out;
}

Status DecodeTiffRgbInto(std::span<const std::uint8_t> bytes, ColorImage& out) {
  tiff::MemFile f;
  f.in = bytes;
  TIFF* t = nullptr;
  auto layout = tiff::OpenForRead(bytes, f, t, tiff::Want::kRgb8);
  tiff::Closer close{t};
  if (!layout) return Unexpected(layout.error());
  const tiff::Layout& l = *layout;
  out.Resize(static_cast<int>(l.width), static_cast<int>(l.height));
  return tiff::ReadPixels(
      t, f, l, [&](std::uint32_t y, std::uint32_t x0, const std::uint8_t* src, std::uint32_t n) {
        Rgb8* dst = &out(static_cast<int>(x0), static_cast<int>(l.flip ? l.height - 1 - y : y));
        if (l.samples == 3) {
          std::memcpy(dst, src, std::size_t{n} * 3);
        } else if (l.samples == 4) {  // RGBA: the alpha sample is dropped
          for (std::uint32_t i = 0; i < n; ++i)
            dst[i] = {src[4 * i], src[4 * i + 1], src[4 * i + 2]};
        } else {
          for (std::uint32_t i = 0; i < n; ++i) dst[i] = {src[i], src[i], src[i]};
        }
      });
}

Expected<ColorImage> DecodeTiffRgb(std::span<const std::uint8_t> bytes) {
  ColorImage out;
  TELEMESH_RETURN_IF_ERROR(DecodeTiffRgbInto(bytes, out));
  return out;
}

namespace tiff {
namespace {

std::uint16_t CompressionTag(TiffCompression c) {
  switch (c) {
    case TiffCompression::kNone:
      return COMPRESSION_NONE;
    case TiffCompression::kLzw:
      return COMPRESSION_LZW;
    case TiffCompression::kDeflate:
      return COMPRESSION_ADOBE_DEFLATE;
    case TiffCompression::kPackBits:
      return COMPRESSION_PACKBITS;
  }
  return COMPRESSION_NONE;
}

// Writes one image of `samples` x `bits` samples per pixel; rows come from `row(y)`.
template <typename T>
Expected<std::vector<std::uint8_t>> EncodeAny(ImageView<const T> image, std::uint16_t samples,
                                              std::uint16_t bits, std::uint16_t photometric,
                                              const TiffWriteOptions& o) {
  if (image.empty())
    return MakeError(ErrorCode::kInvalidArgument, "cannot encode an empty image as TIFF");
  if (static_cast<std::uint32_t>(image.width()) > kMaxSide ||
      static_cast<std::uint32_t>(image.height()) > kMaxSide) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("TIFF of {} x {} pixels: at most {} per side", image.width(),
                                 image.height(), kMaxSide));
  }
  if (o.tile_size < 0 || o.tile_size % 16 != 0 || o.tile_size > 4096) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("TIFF tile size {} is not 0 or a multiple of 16 up to 4096", o.tile_size));
  }
  if (o.rows_per_strip < 0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("TIFF rows per strip {} is negative", o.rows_per_strip));
  }
  std::vector<std::uint8_t> out;
  MemFile f;
  f.out = &out;
  TIFF* t = Open(f, o.big_endian ? "wb" : "wl");
  if (!t)
    return MakeError(ErrorCode::kInternal, fmt::format("libtiff could not start: {}", Said(f)));
  Closer close{t};
  const auto w = static_cast<std::uint32_t>(image.width());
  const auto h = static_cast<std::uint32_t>(image.height());
  const std::uint16_t compression = CompressionTag(o.compression);
  TIFFSetField(t, TIFFTAG_IMAGEWIDTH, w);
  TIFFSetField(t, TIFFTAG_IMAGELENGTH, h);
  TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, samples);
  TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, bits);
  TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
  TIFFSetField(t, TIFFTAG_PHOTOMETRIC, photometric);
  TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  TIFFSetField(t, TIFFTAG_ORIENTATION, ORIENTATION_TOPLEFT);
  TIFFSetField(t, TIFFTAG_COMPRESSION, compression);
  // Horizontal differencing: neighbouring depth values are close, so LZW/Deflate shrink more.
  if (compression == COMPRESSION_LZW || compression == COMPRESSION_ADOBE_DEFLATE)
    TIFFSetField(t, TIFFTAG_PREDICTOR, PREDICTOR_HORIZONTAL);
  const std::size_t pixel_bytes = std::size_t{samples} * (bits / 8);
  bool ok = true;
  if (o.tile_size > 0) {
    const auto ts = static_cast<std::uint32_t>(o.tile_size);
    TIFFSetField(t, TIFFTAG_TILEWIDTH, ts);
    TIFFSetField(t, TIFFTAG_TILELENGTH, ts);
    std::vector<std::uint8_t> tile(std::size_t{ts} * ts * pixel_bytes);
    for (std::uint32_t ty = 0; ty < h && ok; ty += ts) {
      for (std::uint32_t tx = 0; tx < w && ok; tx += ts) {
        std::fill(tile.begin(), tile.end(), std::uint8_t{0});
        const std::uint32_t n = std::min(ts, w - tx);
        for (std::uint32_t y = ty; y < std::min(ty + ts, h); ++y) {
          std::memcpy(tile.data() + std::size_t{y - ty} * ts * pixel_bytes,
                      &image(static_cast<int>(tx), static_cast<int>(y)), n * pixel_bytes);
        }
        // libtiff swaps bytes in place for a big-endian file: it gets a copy.
        ok = TIFFWriteEncodedTile(t, TIFFComputeTile(t, tx, ty, 0, 0), tile.data(),
                                  static_cast<tmsize_t>(tile.size())) >= 0;
      }
    }
  } else {
    TIFFSetField(t, TIFFTAG_ROWSPERSTRIP,
                 TIFFDefaultStripSize(t, static_cast<std::uint32_t>(o.rows_per_strip)));
    std::vector<std::uint8_t> row(std::size_t{w} * pixel_bytes);
    for (std::uint32_t y = 0; y < h && ok; ++y) {
      std::memcpy(row.data(), image.Row(static_cast<int>(y)).data(), row.size());
      ok = TIFFWriteScanline(t, row.data(), y, 0) >= 0;
    }
  }
  ok = ok && TIFFWriteDirectory(t) != 0;
  close.t = nullptr;
  TIFFClose(t);
  if (!ok || !f.errors.empty())
    return MakeError(ErrorCode::kInternal, fmt::format("TIFF encoding failed: {}", Said(f)));
  return out;
}

}  // namespace
}  // namespace tiff

Expected<std::vector<std::uint8_t>> EncodeTiff(ImageView<const std::uint16_t> image,
                                               const TiffWriteOptions& options) {
  return tiff::EncodeAny(image, 1, 16, PHOTOMETRIC_MINISBLACK, options);
}

Expected<std::vector<std::uint8_t>> EncodeTiff(ImageView<const Rgb8> image,
                                               const TiffWriteOptions& options) {
  return tiff::EncodeAny(image, 3, 8, PHOTOMETRIC_RGB, options);
}

}  // namespace telemesh::io
