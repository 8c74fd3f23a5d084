// Lossless 16-bit depth in a zstd file (`.depth.zst`, docs/formats.md): a 20-byte header (magic
// "TMDZ", version, predictor, width, height, depth units per metre), then one zstd frame of the
// pixels. With the predictor on, the header is followed by the sorted table of the depth values
// that occur; each pixel is stored as its rank in that table, as the zigzagged difference from the
// JPEG-LS median prediction of its neighbours' ranks, split into a low-byte and a high-byte plane.
// On quantized sensor depth that is about a fifth smaller than 16-bit PNG.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::io {

inline constexpr std::size_t kDepthZstdHeaderBytes = 20;

struct DepthZstdOptions {
  int level = 1;        // zstd level 1-19 (1: as small as 3 on sensor depth here, and faster)
  bool predict = true;  // value table + median prediction of ranks + byte planes before zstd
};

struct DepthZstdHeader {
  int width = 0, height = 0;
  float units_per_m = 1000.0f;
  bool predicted = false;
  int table_size = 0;              // predictor 1: entries of the value table
  std::size_t payload_offset = 0;  // where the zstd frame starts
};

// Reads and checks the header only: magic, version 1, predictor 0 or 1, 1 <= width, height <=
// 65535, at most kMaxImagePixels pixels, a finite positive depth scale, and a zstd frame whose
// stated content size is exactly width * height * 2 bytes. Nothing is allocated, so a 10^9 x 10^9
// header costs nothing.
Expected<DepthZstdHeader> ParseDepthZstdHeader(std::span<const std::uint8_t> bytes);

// Encodes `depth` (any stride). Errors: an empty image, a scale that is not finite and positive.
Expected<std::vector<std::uint8_t>> EncodeDepthZstd(ImageView<const std::uint16_t> depth,
                                                    float units_per_m,
                                                    const DepthZstdOptions& options = {});

// Decodes into `out`, reusing its allocation when it is big enough; `scratch` is the byte buffer of
// the planes (kept by the caller across frames). On error `out` holds unspecified pixels. Safe on
// any bytes.
Status DecodeDepthZstdInto(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out,
                           std::vector<std::uint8_t>& scratch, DepthZstdHeader* header = nullptr);
Expected<Image<std::uint16_t>> DecodeDepthZstd(std::span<const std::uint8_t> bytes,
                                               DepthZstdHeader* header = nullptr);

// File helpers; errors name the file.
Expected<Image<std::uint16_t>> ReadDepthZstd(const std::filesystem::path& path,
                                             DepthZstdHeader* header = nullptr);
Status WriteDepthZstd(const std::filesystem::path& path, ImageView<const std::uint16_t> depth,
                      float units_per_m, const DepthZstdOptions& options = {});

}  // namespace telemesh::io
