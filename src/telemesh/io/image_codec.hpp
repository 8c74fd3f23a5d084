// PNG, JPEG, TIFF and Netpbm (PGM/PPM) in memory and on disk. Decoders distrust their input: sizes
// are checked against kMaxImagePixels before anything is allocated, and every libpng, libjpeg and
// libtiff error becomes an Error (nothing is printed). The TIFF and Netpbm functions keep no state
// between calls (libtiff's messages go to per-call handlers): several threads may call them.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::io {

// Decoded PNG of any supported layout. Exactly one of the images is filled.
struct DecodedPng {
  int bit_depth = 8;          // 8 or 16
  int channels = 0;           // 1 (gray), 3 (RGB); palette and alpha are expanded/stripped to these
  Image<std::uint8_t> gray8;  // channels == 1, bit_depth == 8
  Image<std::uint16_t> gray16;  // channels == 1, bit_depth == 16 (depth maps)
  ColorImage rgb8;              // channels == 3, bit_depth 8 (16-bit RGB is reduced to 8 bits)
};

Expected<DecodedPng> DecodePng(std::span<const std::uint8_t> bytes);

// 16-bit single-channel PNG as depth maps are stored (TUM, 7-Scenes, Redwood, the rig folder). An
// 8-bit file is refused with kUnsupported, since it cannot be depth.
Expected<Image<std::uint16_t>> DecodePngGray16(std::span<const std::uint8_t> bytes);
// 8-bit PNG as RGB (gray is replicated).
Expected<ColorImage> DecodePngRgb(std::span<const std::uint8_t> bytes);
// 8-bit single-channel PNG (masks, labels); RGB input is refused.
Expected<Image<std::uint8_t>> DecodePngGray8(std::span<const std::uint8_t> bytes);

// The same decoders into a caller's image, reusing its allocation when it is big enough (per-frame
// buffers, docs/benchmarks.md, "Machine and peer facts": first touch of fresh memory is expensive
// here). On error `out` holds unspecified pixels.
Status DecodePngGray16Into(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out);
Status DecodePngRgbInto(std::span<const std::uint8_t> bytes, ColorImage& out);
Status DecodeJpegInto(std::span<const std::uint8_t> bytes, ColorImage& out);

// zlib level 0-9; 1 is fast enough for live recording.
Expected<std::vector<std::uint8_t>> EncodePng(ImageView<const std::uint16_t> image, int level = 6);
Expected<std::vector<std::uint8_t>> EncodePng(ImageView<const std::uint8_t> image, int level = 6);
Expected<std::vector<std::uint8_t>> EncodePng(ImageView<const Rgb8> image, int level = 6);

// JPEG (baseline or progressive) to RGB; grayscale JPEGs are replicated to RGB.
Expected<ColorImage> DecodeJpeg(std::span<const std::uint8_t> bytes);
// quality 1-100.
Expected<std::vector<std::uint8_t>> EncodeJpeg(ImageView<const Rgb8> image, int quality = 90);

// Decodes a JPEG of exactly out.width() x out.height() pixels into the view, which may be a
// sub-rectangle of a larger image (no copy); kOutOfRange naming both sizes when they differ.
Status DecodeJpegInto(std::span<const std::uint8_t> bytes, ImageView<Rgb8> out);

// A JPEG compressor that keeps its TurboJPEG handle and output buffer from call to call, so that
// a live loop allocates nothing once the buffer has grown to its largest image. The image may be
// any view (a sub-rectangle of a larger image is compressed in place, without a copy). 4:2:0
// chroma, fast DCT, as EncodeJpeg. One per thread.
class JpegEncoder {
 public:
  JpegEncoder() = default;
  ~JpegEncoder();
  JpegEncoder(const JpegEncoder&) = delete;
  JpegEncoder& operator=(const JpegEncoder&) = delete;
  // quality 1-100. The bytes stay valid until the next call or the encoder's end.
  Expected<std::span<const std::uint8_t>> Encode(ImageView<const Rgb8> image, int quality = 90);

 private:
  void* handle_ = nullptr;           // tjhandle
  unsigned char* buffer_ = nullptr;  // tjAlloc'd
  unsigned long capacity_ = 0;
};

// TIFF (libtiff): the first image of the file, in strips or tiles, uncompressed, LZW, Deflate or
// PackBits (with or without the horizontal predictor), little- or big-endian, Orientation 1 or 4.
// Depth is one 16-bit unsigned min-is-black sample per pixel; anything else (colour, 8 or 32 bits,
// float, several samples) is kUnsupported naming the TIFF field and its value. Sides 1-65535.
Expected<Image<std::uint16_t>> DecodeTiffGray16(std::span<const std::uint8_t> bytes);
Status DecodeTiffGray16Into(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out);
// 8-bit RGB, RGBA (alpha dropped) or gray (replicated) TIFF, interleaved samples.
Expected<ColorImage> DecodeTiffRgb(std::span<const std::uint8_t> bytes);
Status DecodeTiffRgbInto(std::span<const std::uint8_t> bytes, ColorImage& out);

enum class TiffCompression { kNone, kLzw, kDeflate, kPackBits };
struct TiffWriteOptions {
  TiffCompression compression = TiffCompression::kDeflate;  // LZW/Deflate use the predictor
  bool big_endian = false;                                  // "MM" instead of "II"
  int tile_size = 0;       // 0: strips; else square tiles of this side (a multiple of 16, <= 4096)
  int rows_per_strip = 0;  // 0: libtiff's default (about 8 KiB per strip)
};
Expected<std::vector<std::uint8_t>> EncodeTiff(ImageView<const std::uint16_t> image,
                                               const TiffWriteOptions& options = {});
Expected<std::vector<std::uint8_t>> EncodeTiff(ImageView<const Rgb8> image,
                                               const TiffWriteOptions& options = {});

// Netpbm PGM depth: binary P5 (samples big-endian, as the Netpbm specification says) or plain P2,
// '#' comments in the header, maxval 256-65535. Samples are raw depth units, not rescaled by
// maxval; one above maxval is kCorrupt naming the pixel. maxval < 256 (8-bit PGM) is kUnsupported:
// 8 bits cannot hold depth. Bytes after the first image are ignored.
Expected<Image<std::uint16_t>> DecodePgm16(std::span<const std::uint8_t> bytes);
Status DecodePgm16Into(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out);
// Binary PPM (P6), any maxval, scaled to 8 bits per channel.
Expected<ColorImage> DecodePpmRgb(std::span<const std::uint8_t> bytes);
Status DecodePpmRgbInto(std::span<const std::uint8_t> bytes, ColorImage& out);
// maxval 256-65535; a pixel above it is kInvalidArgument. `plain` writes P2 instead of P5.
Expected<std::vector<std::uint8_t>> EncodePgm(ImageView<const std::uint16_t> image,
                                              int maxval = 65535, bool plain = false);
Expected<std::vector<std::uint8_t>> EncodePpm(ImageView<const Rgb8> image);

// File helpers: the error names the file. The format follows the extension: depth .png, .tif/.tiff,
// .pgm; colour .png, .jpg/.jpeg, .tif/.tiff, .ppm. Any other extension is decided by the file's
// signature.
Expected<Image<std::uint16_t>> ReadDepthImage(const std::filesystem::path& path);
Expected<ColorImage> ReadColorImage(const std::filesystem::path& path);
Expected<Image<std::uint8_t>> ReadMaskPng(const std::filesystem::path& path);
// File helpers that reuse `out`'s allocation; errors name the file.
Status ReadDepthImageInto(const std::filesystem::path& path, Image<std::uint16_t>& out);
Status ReadColorImageInto(const std::filesystem::path& path, ColorImage& out);
// The older names of ReadDepthImage / ReadDepthImageInto: the same readers, every depth format.
Expected<Image<std::uint16_t>> ReadDepthPng(const std::filesystem::path& path);
Status ReadDepthPngInto(const std::filesystem::path& path, Image<std::uint16_t>& out);
Status WriteDepthPng(const std::filesystem::path& path, ImageView<const std::uint16_t> image,
                     int level = 6);
Status WriteMaskPng(const std::filesystem::path& path, ImageView<const std::uint8_t> image,
                    int level = 6);
Status WriteColorImage(const std::filesystem::path& path, ImageView<const Rgb8> image,
                       int jpeg_quality = 90);

}  // namespace telemesh::io
