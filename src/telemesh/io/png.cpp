// PNG through libpng's classic API. libpng reports errors by longjmp, so every function that may
// jump holds only trivially destructible locals; C++ objects are allocated between the header and
// the row passes.
#include <png.h>

#include <csetjmp>
#include <cstring>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace {

struct ReadState {
  const std::uint8_t* data;
  std::size_t size;
  std::size_t pos;
  char message[256];
};

void ReadCallback(png_structp png, png_bytep out, png_size_t n) {
  auto* s = static_cast<ReadState*>(png_get_io_ptr(png));
  if (n > s->size - s->pos) png_error(png, "file is truncated");
  std::memcpy(out, s->data + s->pos, n);
  s->pos += n;
}

void ErrorCallback(png_structp png, png_const_charp msg) {
  auto* s = static_cast<ReadState*>(png_get_error_ptr(png));
  std::snprintf(s->message, sizeof s->message, "%s", msg);
  png_longjmp(png, 1);
}
void WarningCallback(png_structp, png_const_charp) {}

struct Header {
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, channels = 0;
};

// Reads the header and sets the transforms that reduce every PNG to gray or RGB at 8 or 16 bits.
bool ReadHeader(png_structp png, png_infop info, Header* h) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_info(png, info);
  int color_type = png_get_color_type(png, info);
  int bit_depth = png_get_bit_depth(png, info);
  if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if (color_type == PNG_COLOR_TYPE_GRAY && bit_depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (png_get_valid(png, info, PNG_INFO_tRNS)) png_set_tRNS_to_alpha(png);
  if (color_type & PNG_COLOR_MASK_ALPHA || png_get_valid(png, info, PNG_INFO_tRNS))
    png_set_strip_alpha(png);
  if (bit_depth == 16)
    png_set_swap(png);  // PNG is big-endian; our buffers are native (little-endian) uint16
  png_read_update_info(png, info);
  h->width = png_get_image_width(png, info);
  h->height = png_get_image_height(png, info);
  h->bit_depth = png_get_bit_depth(png, info);
  h->channels = png_get_channels(png, info);
  return true;
}

bool ReadRows(png_structp png, png_bytep* rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_image(png, rows);
  png_read_end(png, nullptr);
  return true;
}

// DecodePng, writing 16-bit gray or 8-bit RGB into `reuse16` / `reuse_rgb` when given (their
// allocations are kept when big enough: per-frame buffers are reused: first touch of memory is
// expensive here), else into the result.
Expected<DecodedPng> DecodePngImpl(std::span<const std::uint8_t> bytes,
                                   Image<std::uint16_t>* reuse16, ColorImage* reuse_rgb) {
  if (bytes.size() < 8 || png_sig_cmp(bytes.data(), 0, 8) != 0) {
    return MakeError(ErrorCode::kCorrupt, "not a PNG file (bad signature)");
  }
  // Name an absurd size before libpng refuses it with a generic message: IHDR is the first chunk,
  // its width and height the big-endian words at bytes 16 and 20.
  if (bytes.size() >= 24 && std::memcmp(bytes.data() + 12, "IHDR", 4) == 0) {
    auto be32 = [&](std::size_t o) {
      return (std::uint32_t{bytes[o]} << 24) | (std::uint32_t{bytes[o + 1]} << 16) |
             (std::uint32_t{bytes[o + 2]} << 8) | std::uint32_t{bytes[o + 3]};
    };
    const std::uint32_t hw = be32(16), hh = be32(20);
    if (hw > (1u << 16) || hh > (1u << 16)) {
      return MakeError(
          ErrorCode::kOutOfRange,
          fmt::format("PNG header says {} x {} pixels, more than 65536 per side", hw, hh));
    }
  }
  ReadState state{bytes.data(), bytes.size(), 0, {0}};
  png_structp png =
      png_create_read_struct(PNG_LIBPNG_VER_STRING, &state, ErrorCallback, WarningCallback);
  if (!png) return MakeError(ErrorCode::kInternal, "libpng could not start");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return MakeError(ErrorCode::kInternal, "libpng could not start");
  }
  // libpng's own limits stop absurd sizes before its first allocation.
  png_set_user_limits(png, 1u << 16, 1u << 16);
  png_set_chunk_malloc_max(png, 64u << 20);
  png_set_read_fn(png, &state, ReadCallback);

  Header h;
  if (!ReadHeader(png, info, &h)) {
    png_destroy_read_struct(&png, &info, nullptr);
    return MakeError(ErrorCode::kCorrupt, fmt::format("bad PNG header: {}", state.message));
  }
  DecodedPng out;
  out.bit_depth = h.bit_depth;
  const std::int64_t w = h.width, hh = h.height;
  if (w * hh > kMaxImagePixels || w == 0 || hh == 0) {
    png_destroy_read_struct(&png, &info, nullptr);
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("PNG of {} x {} pixels is not a usable size", w, hh));
  }
  const int width = static_cast<int>(w), height = static_cast<int>(hh);
  std::vector<png_bytep> rows(static_cast<std::size_t>(height));
  std::vector<std::uint16_t> rgb16;  // 16-bit RGB, reduced to 8 bits after decoding
  if (h.channels == 1 && h.bit_depth == 16) {
    out.channels = 1;
    Image<std::uint16_t>& dst = reuse16 ? *reuse16 : out.gray16;
    dst.Resize(width, height);
    for (int y = 0; y < height; ++y)
      rows[static_cast<std::size_t>(y)] = reinterpret_cast<png_bytep>(&dst(0, y));
  } else if (h.channels == 1 && h.bit_depth == 8) {
    out.channels = 1;
    out.gray8 = Image<std::uint8_t>(width, height);
    for (int y = 0; y < height; ++y) rows[static_cast<std::size_t>(y)] = &out.gray8(0, y);
  } else if (h.channels == 3 && h.bit_depth == 8) {
    out.channels = 3;
    ColorImage& dst = reuse_rgb ? *reuse_rgb : out.rgb8;
    dst.Resize(width, height);
    for (int y = 0; y < height; ++y)
      rows[static_cast<std::size_t>(y)] = reinterpret_cast<png_bytep>(&dst(0, y));
  } else if (h.channels == 3 && h.bit_depth == 16) {
    out.channels = 3;
    out.bit_depth = 8;
    rgb16.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3);
    for (int y = 0; y < height; ++y) {
      rows[static_cast<std::size_t>(y)] = reinterpret_cast<png_bytep>(
          rgb16.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width) * 3);
    }
  } else {
    png_destroy_read_struct(&png, &info, nullptr);
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("PNG with {} channels at {} bits is not supported", h.channels, h.bit_depth));
  }
  const bool ok = ReadRows(png, rows.data());
  png_destroy_read_struct(&png, &info, nullptr);
  if (!ok) return MakeError(ErrorCode::kCorrupt, fmt::format("bad PNG data: {}", state.message));
  if (!rgb16.empty()) {
    out.rgb8 = ColorImage(width, height);
    std::uint8_t* dst = reinterpret_cast<std::uint8_t*>(out.rgb8.data());
    for (std::size_t i = 0; i < rgb16.size(); ++i)
      dst[i] = static_cast<std::uint8_t>(rgb16[i] >> 8);
  }
  return out;
}

}  // namespace

Expected<DecodedPng> DecodePng(std::span<const std::uint8_t> bytes) {
  return DecodePngImpl(bytes, nullptr, nullptr);
}

Status DecodePngGray16Into(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out) {
  TELEMESH_ASSIGN_OR_RETURN(DecodedPng png, DecodePngImpl(bytes, &out, nullptr));
  if (png.channels != 1 || png.bit_depth != 16) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("expected a 16-bit gray PNG, found {} channel(s) at {} bits",
                                 png.channels, png.bit_depth));
  }
  return {};
}

Status DecodePngRgbInto(std::span<const std::uint8_t> bytes, ColorImage& out) {
  TELEMESH_ASSIGN_OR_RETURN(DecodedPng png, DecodePngImpl(bytes, nullptr, &out));
  if (png.channels == 3 && png.rgb8.empty()) return {};  // decoded in place (8-bit RGB)
  if (png.channels == 3) {
    out = std::move(png.rgb8);  // 16-bit RGB reduced to 8 bits
    return {};
  }
  if (png.bit_depth != 8)
    return MakeError(ErrorCode::kUnsupported, "expected a colour PNG, found 16-bit gray");
  out.Resize(png.gray8.width(), png.gray8.height());
  for (std::size_t i = 0; i < out.size(); ++i) {
    const std::uint8_t g = png.gray8.data()[i];
    out.data()[i] = {g, g, g};
  }
  return {};
}

Expected<Image<std::uint16_t>> DecodePngGray16(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(DecodedPng png, DecodePng(bytes));
  if (png.channels != 1 || png.bit_depth != 16) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("expected a 16-bit gray PNG, found {} channel(s) at {} bits",
                                 png.channels, png.bit_depth));
  }
  return std::move(png.gray16);
}

Expected<ColorImage> DecodePngRgb(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(DecodedPng png, DecodePng(bytes));
  if (png.channels == 3) return std::move(png.rgb8);
  if (png.bit_depth != 8)
    return MakeError(ErrorCode::kUnsupported, "expected a colour PNG, found 16-bit gray");
  ColorImage rgb(png.gray8.width(), png.gray8.height());
  for (std::size_t i = 0; i < rgb.size(); ++i) {
    const std::uint8_t g = png.gray8.data()[i];
    rgb.data()[i] = {g, g, g};
  }
  return rgb;
}

Expected<Image<std::uint8_t>> DecodePngGray8(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(DecodedPng png, DecodePng(bytes));
  if (png.channels != 1 || png.bit_depth != 8) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("expected an 8-bit gray PNG, found {} channel(s) at {} bits",
                                 png.channels, png.bit_depth));
  }
  return std::move(png.gray8);
}

namespace {

void WriteCallback(png_structp png, png_bytep data, png_size_t n) {
  auto* out = static_cast<std::vector<std::uint8_t>*>(png_get_io_ptr(png));
  out->insert(out->end(), data, data + n);
}
void FlushCallback(png_structp) {}

bool WriteRows(png_structp png, png_infop info, png_uint_32 w, png_uint_32 h, int bit_depth,
               int color_type, int level, png_bytep* rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_IHDR(png, info, w, h, bit_depth, color_type, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, level);
  if (level <= 2) png_set_filter(png, 0, PNG_FILTER_SUB);  // fast path for live recording
  png_write_info(png, info);
  if (bit_depth == 16) png_set_swap(png);
  png_write_image(png, rows);
  png_write_end(png, nullptr);
  return true;
}

template <typename T>
Expected<std::vector<std::uint8_t>> EncodeAny(ImageView<const T> image, int bit_depth,
                                              int color_type, int level) {
  if (image.empty())
    return MakeError(ErrorCode::kInvalidArgument, "cannot encode an empty image as PNG");
  if (level < 0 || level > 9) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("PNG level {} is not in 0-9", level));
  }
  std::vector<std::uint8_t> out;
  ReadState err{nullptr, 0, 0, {0}};
  png_structp png =
      png_create_write_struct(PNG_LIBPNG_VER_STRING, &err, ErrorCallback, WarningCallback);
  if (!png) return MakeError(ErrorCode::kInternal, "libpng could not start");
  png_infop info = png_create_info_struct(png);
  png_set_write_fn(png, &out, WriteCallback, FlushCallback);
  std::vector<png_bytep> rows(static_cast<std::size_t>(image.height()));
  for (int y = 0; y < image.height(); ++y) {
    rows[static_cast<std::size_t>(y)] =
        reinterpret_cast<png_bytep>(const_cast<T*>(image.Row(y).data()));
  }
  const bool ok = WriteRows(png, info, static_cast<png_uint_32>(image.width()),
                            static_cast<png_uint_32>(image.height()), bit_depth, color_type, level,
                            rows.data());
  png_destroy_write_struct(&png, &info);
  if (!ok)
    return MakeError(ErrorCode::kInternal, fmt::format("PNG encoding failed: {}", err.message));
  return out;
}

}  // namespace

Expected<std::vector<std::uint8_t>> EncodePng(ImageView<const std::uint16_t> image, int level) {
  return EncodeAny(image, 16, PNG_COLOR_TYPE_GRAY, level);
}
Expected<std::vector<std::uint8_t>> EncodePng(ImageView<const std::uint8_t> image, int level) {
  return EncodeAny(image, 8, PNG_COLOR_TYPE_GRAY, level);
}
Expected<std::vector<std::uint8_t>> EncodePng(ImageView<const Rgb8> image, int level) {
  return EncodeAny(image, 8, PNG_COLOR_TYPE_RGB, level);
}

}  // namespace telemesh::io
