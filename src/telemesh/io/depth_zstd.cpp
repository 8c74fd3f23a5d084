#include "telemesh/io/depth_zstd.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <zstd.h>

#include "telemesh/core/little_endian.hpp"
#include "telemesh/io/file.hpp"

namespace telemesh::io {
namespace {

constexpr std::uint8_t kMagic[4] = {'T', 'M', 'D', 'Z'};
constexpr std::uint16_t kVersion = 1;

// JPEG-LS / LOCO-I median edge detector (Weinberger, Seroussi, Sapiro 2000, eq. 2): predicts x from
// its left (a), upper (b) and upper-left (c) neighbours. Edges at depth discontinuities pick the
// smooth side.
inline int Med(int a, int b, int c) {
  const int mx = std::max(a, b), mn = std::min(a, b);
  if (c >= mx) return mn;
  if (c <= mn) return mx;
  return a + b - c;
}

inline int Predict(const std::uint16_t* row, const std::uint16_t* up, int x) {
  if (!up) return x > 0 ? row[x - 1] : 0;
  if (x == 0) return up[0];
  return Med(row[x - 1], up[x], up[x - 1]);
}

// Residual mod 2^16, zigzagged so small negative and positive residuals are both small numbers.
inline std::uint16_t ZigZag(int residual) {
  const auto r = static_cast<std::int16_t>(static_cast<std::uint16_t>(residual));
  return static_cast<std::uint16_t>((static_cast<std::uint16_t>(r) << 1) ^
                                    static_cast<std::uint16_t>(r >> 15));
}
inline int UnZigZag(std::uint16_t z) { return static_cast<int>(z >> 1) ^ -static_cast<int>(z & 1); }

Error Bad(const std::string& what) {
  return Error{ErrorCode::kCorrupt, fmt::format("depth.zst: {}", what)};
}

}  // namespace

Expected<DepthZstdHeader> ParseDepthZstdHeader(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < kDepthZstdHeaderBytes) {
    return Unexpected(Bad(fmt::format("{} bytes, shorter than the {}-byte header", bytes.size(),
                                      kDepthZstdHeaderBytes)));
  }
  const std::uint8_t* p = bytes.data();
  if (std::memcmp(p, kMagic, 4) != 0)
    return Unexpected(Bad("no TMDZ magic (not a telemesh zstd depth file)"));
  const std::uint16_t version = Load16(p + 4), predictor = Load16(p + 6);
  if (version != kVersion) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("depth.zst: version {} (this build reads 1)", version));
  }
  if (predictor > 1) return Unexpected(Bad(fmt::format("predictor {} is not 0 or 1", predictor)));
  const std::uint32_t w = Load32(p + 8), h = Load32(p + 12);
  float scale;
  std::memcpy(&scale, p + 16, 4);  // little-endian hosts only, like the rest of the io stage
  if (w < 1 || h < 1 || w > 65535 || h > 65535 ||
      static_cast<std::int64_t>(w) * static_cast<std::int64_t>(h) > kMaxImagePixels) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("depth.zst: header size {} x {} is outside 1-65535 per "
                                 "side and 2^28 pixels",
                                 w, h));
  }
  if (!std::isfinite(scale) || scale <= 0.0f || scale > 1e6f) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("depth.zst: depth scale {} is not in (0, 10^6]", scale));
  }
  DepthZstdHeader hd;
  hd.width = static_cast<int>(w);
  hd.height = static_cast<int>(h);
  hd.units_per_m = scale;
  hd.predicted = predictor == 1;
  hd.payload_offset = kDepthZstdHeaderBytes;
  if (hd.predicted) {
    // The value table: u32 count, then that many strictly increasing uint16 values.
    if (bytes.size() < kDepthZstdHeaderBytes + 4)
      return Unexpected(Bad("truncated before the value table"));
    const std::uint32_t count = Load32(p + kDepthZstdHeaderBytes);
    if (count < 1 || count > 65536)
      return Unexpected(Bad(fmt::format("value table of {} entries (1-65536)", count)));
    hd.table_size = static_cast<int>(count);
    hd.payload_offset = kDepthZstdHeaderBytes + 4 + 2 * std::size_t{count};
    if (bytes.size() < hd.payload_offset) {
      return Unexpected(Bad(fmt::format("the value table of {} entries is truncated", count)));
    }
  }
  const std::uint64_t want = std::uint64_t{w} * h * 2;
  const unsigned long long stated =
      ZSTD_getFrameContentSize(p + hd.payload_offset, bytes.size() - hd.payload_offset);
  if (stated == ZSTD_CONTENTSIZE_ERROR) return Unexpected(Bad("the payload is not a zstd frame"));
  if (stated == ZSTD_CONTENTSIZE_UNKNOWN || stated != want) {
    return Unexpected(
        Bad(fmt::format("the zstd frame holds {} bytes, {} x {} depth needs {}",
                        stated == ZSTD_CONTENTSIZE_UNKNOWN ? std::string("an unknown number of")
                                                           : std::to_string(stated),
                        w, h, want)));
  }
  return hd;
}

Expected<std::vector<std::uint8_t>> EncodeDepthZstd(ImageView<const std::uint16_t> depth,
                                                    float units_per_m,
                                                    const DepthZstdOptions& options) {
  const int w = depth.width(), h = depth.height();
  if (w < 1 || h < 1 || w > 65535 || h > 65535) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("depth.zst: cannot encode a {} x {} image", w, h));
  }
  if (!std::isfinite(units_per_m) || units_per_m <= 0.0f || units_per_m > 1e6f) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("depth.zst: depth scale {} is not in (0, 10^6]", units_per_m));
  }
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  // Predictor 1 works on the ranks of the values that occur: depth sensors quantize (Kinect v1
  // steps by several mm at 2 m), so neighbouring ranks differ by 0 or 1 where the raw values jump
  // by the step.
  std::vector<std::uint16_t> table, rank;
  if (options.predict) {
    std::vector<std::uint8_t> seen(65536, 0);
    for (int y = 0; y < h; ++y)
      for (const std::uint16_t v : depth.Row(y)) seen[v] = 1;
    rank.assign(65536, 0);
    for (std::size_t v = 0; v < seen.size(); ++v) {
      if (!seen[v]) continue;
      rank[v] = static_cast<std::uint16_t>(table.size());
      table.push_back(static_cast<std::uint16_t>(v));
    }
  }
  std::vector<std::uint8_t> planes(2 * n);
  std::vector<std::uint16_t> prev(options.predict ? static_cast<std::size_t>(w) : 0),
      cur(options.predict ? static_cast<std::size_t>(w) : 0);
  for (int y = 0; y < h; ++y) {
    const std::uint16_t* row = depth.Row(y).data();
    const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
    if (!options.predict) {
      for (int x = 0; x < w; ++x) {
        const std::size_t i = base + static_cast<std::size_t>(x);
        planes[2 * i] = static_cast<std::uint8_t>(row[x]);  // plain uint16 little-endian
        planes[2 * i + 1] = static_cast<std::uint8_t>(row[x] >> 8);
      }
      continue;
    }
    for (int x = 0; x < w; ++x) cur[static_cast<std::size_t>(x)] = rank[row[x]];
    for (int x = 0; x < w; ++x) {
      const std::size_t i = base + static_cast<std::size_t>(x);
      const std::uint16_t z = ZigZag(cur[static_cast<std::size_t>(x)] -
                                     Predict(cur.data(), y > 0 ? prev.data() : nullptr, x));
      planes[i] = static_cast<std::uint8_t>(z);           // low bytes first,
      planes[n + i] = static_cast<std::uint8_t>(z >> 8);  // then high bytes (mostly 0)
    }
    std::swap(prev, cur);
  }
  const std::size_t table_bytes = options.predict ? 4 + 2 * table.size() : 0;
  const std::size_t head = kDepthZstdHeaderBytes + table_bytes;
  std::vector<std::uint8_t> out(head + ZSTD_compressBound(planes.size()));
  std::memcpy(out.data(), kMagic, 4);
  Store16(out.data() + 4, kVersion);
  Store16(out.data() + 6, options.predict ? 1 : 0);
  Store32(out.data() + 8, static_cast<std::uint32_t>(w));
  Store32(out.data() + 12, static_cast<std::uint32_t>(h));
  std::memcpy(out.data() + 16, &units_per_m, 4);
  if (options.predict) {
    Store32(out.data() + kDepthZstdHeaderBytes, static_cast<std::uint32_t>(table.size()));
    for (std::size_t k = 0; k < table.size(); ++k)
      Store16(out.data() + kDepthZstdHeaderBytes + 4 + 2 * k, table[k]);
  }
  const int level = std::clamp(options.level, 1, ZSTD_maxCLevel());
  const std::size_t z =
      ZSTD_compress(out.data() + head, out.size() - head, planes.data(), planes.size(), level);
  if (ZSTD_isError(z)) {
    return MakeError(ErrorCode::kInternal,
                     fmt::format("depth.zst: zstd: {}", ZSTD_getErrorName(z)));
  }
  out.resize(head + z);
  return out;
}

Status DecodeDepthZstdInto(std::span<const std::uint8_t> bytes, Image<std::uint16_t>& out,
                           std::vector<std::uint8_t>& scratch, DepthZstdHeader* header) {
  TELEMESH_ASSIGN_OR_RETURN(DepthZstdHeader hd, ParseDepthZstdHeader(bytes));
  const int w = hd.width, h = hd.height;
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  scratch.resize(2 * n);  // bounded by the header checks: at most 2^29 bytes
  const std::size_t got =
      ZSTD_decompress(scratch.data(), scratch.size(), bytes.data() + hd.payload_offset,
                      bytes.size() - hd.payload_offset);
  if (ZSTD_isError(got))
    return Unexpected(Bad(fmt::format("zstd: {} (truncated or corrupt)", ZSTD_getErrorName(got))));
  if (got != scratch.size())
    return Unexpected(Bad(fmt::format("zstd gave {} bytes, expected {}", got, scratch.size())));
  out.Resize(w, h);
  if (!hd.predicted) {
    for (std::size_t i = 0; i < n; ++i) {
      out.data()[i] = static_cast<std::uint16_t>(scratch[2 * i] | (scratch[2 * i + 1] << 8));
    }
  } else {
    // Ranks first (the prediction runs on them), then each rank through the value table.
    const std::uint8_t* lo = scratch.data();
    const std::uint8_t* hi = scratch.data() + n;
    for (int y = 0; y < h; ++y) {
      std::uint16_t* row = out.Row(y).data();
      const std::uint16_t* up = y > 0 ? out.Row(y - 1).data() : nullptr;
      const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
      for (int x = 0; x < w; ++x) {
        const std::size_t i = base + static_cast<std::size_t>(x);
        const auto z = static_cast<std::uint16_t>(lo[i] | (hi[i] << 8));
        row[x] = static_cast<std::uint16_t>(Predict(row, up, x) + UnZigZag(z));
      }
    }
    const std::uint8_t* table = bytes.data() + kDepthZstdHeaderBytes + 4;
    const auto count = static_cast<std::uint16_t>(hd.table_size - 1);  // the largest valid rank
    std::uint16_t prev = 0;
    for (int k = 0; k < hd.table_size; ++k) {
      const std::uint16_t v = Load16(table + 2 * k);
      if (k > 0 && v <= prev)
        return Unexpected(Bad(fmt::format("value table entry {} ({}) does not increase", k, v)));
      prev = v;
    }
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint16_t r = out.data()[i];
      if (r > count)
        return Unexpected(Bad(fmt::format("pixel {} has rank {}, the value table has {} entries", i,
                                          r, hd.table_size)));
      out.data()[i] = Load16(table + 2 * std::size_t{r});
    }
  }
  if (header) *header = hd;
  return {};
}

Expected<Image<std::uint16_t>> DecodeDepthZstd(std::span<const std::uint8_t> bytes,
                                               DepthZstdHeader* header) {
  Image<std::uint16_t> out;
  std::vector<std::uint8_t> scratch;
  TELEMESH_RETURN_IF_ERROR(DecodeDepthZstdInto(bytes, out, scratch, header));
  return out;
}

Expected<Image<std::uint16_t>> ReadDepthZstd(const std::filesystem::path& path,
                                             DepthZstdHeader* header) {
  return DecodeFile(path,
                    [&](std::span<const std::uint8_t> b) { return DecodeDepthZstd(b, header); });
}

Status WriteDepthZstd(const std::filesystem::path& path, ImageView<const std::uint16_t> depth,
                      float units_per_m, const DepthZstdOptions& options) {
  auto bytes = EncodeDepthZstd(depth, units_per_m, options);
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

}  // namespace telemesh::io
