#include "telemesh/fusion/internal/block_codec.hpp"

#include <zstd.h>

#include <cstring>

#include <fmt/format.h>

namespace telemesh::fusion::internal {
namespace {

constexpr std::uint32_t kMagic = 0x4B4C4254;  // "TBLK"
constexpr std::size_t kHeaderBytes = 4 + 4 + 3 * 4;
constexpr std::size_t kFieldBytes = kBlockVoxels * sizeof(float);
constexpr std::size_t kColorBytes = kBlockVoxels * sizeof(Rgb8);
constexpr std::size_t kMaxRawBytes = kHeaderBytes + 2 * kFieldBytes + kColorBytes;
static_assert(sizeof(Rgb8) == 3);

}  // namespace

std::size_t MaxPackedBlockBytes() { return ZSTD_compressBound(kMaxRawBytes); }

Expected<std::size_t> PackBlock(const TsdfVolume& volume, std::size_t id, int zstd_level,
                                BlockCodecScratch& scratch) {
  scratch.raw.resize(kMaxRawBytes);
  scratch.packed.resize(MaxPackedBlockBytes());
  const TsdfBlock& block = volume.block(id);
  const TsdfColorBlock* color = volume.color(id);
  const std::uint32_t flags = color != nullptr ? 1u : 0u;
  std::uint8_t* p = scratch.raw.data();
  std::memcpy(p, &kMagic, 4);
  std::memcpy(p + 4, &flags, 4);
  std::memcpy(p + 8, &block.index.x, 4);
  std::memcpy(p + 12, &block.index.y, 4);
  std::memcpy(p + 16, &block.index.z, 4);
  std::memcpy(p + kHeaderBytes, block.tsdf.data(), kFieldBytes);
  std::memcpy(p + kHeaderBytes + kFieldBytes, block.weight.data(), kFieldBytes);
  std::size_t size = kHeaderBytes + 2 * kFieldBytes;
  if (color != nullptr) {
    std::memcpy(p + size, color->data(), kColorBytes);
    size += kColorBytes;
  }
  const std::size_t n =
      ZSTD_compress(scratch.packed.data(), scratch.packed.size(), p, size, zstd_level);
  if (ZSTD_isError(n)) {
    return MakeError(ErrorCode::kInternal, fmt::format("zstd: {}", ZSTD_getErrorName(n)));
  }
  return n;
}

Expected<BlockIndex> UnpackBlock(std::span<const std::uint8_t> packed,
                                 const std::optional<BlockIndex>& want, TsdfVolume& volume,
                                 BlockCodecScratch& scratch) {
  const auto corrupt = [](const std::string& what) { return MakeError(ErrorCode::kCorrupt, what); };
  scratch.raw.resize(kMaxRawBytes);
  const unsigned long long content = ZSTD_getFrameContentSize(packed.data(), packed.size());
  if (content == ZSTD_CONTENTSIZE_ERROR || content == ZSTD_CONTENTSIZE_UNKNOWN ||
      content > scratch.raw.size()) {
    return corrupt("not a zstd frame of a block");
  }
  const std::size_t n =
      ZSTD_decompress(scratch.raw.data(), scratch.raw.size(), packed.data(), packed.size());
  if (ZSTD_isError(n)) return corrupt(fmt::format("zstd: {}", ZSTD_getErrorName(n)));
  if (n < kHeaderBytes) return corrupt(fmt::format("a block of {} bytes is too short", n));
  const std::uint8_t* p = scratch.raw.data();
  std::uint32_t magic = 0, flags = 0;
  BlockIndex b;
  std::memcpy(&magic, p, 4);
  std::memcpy(&flags, p + 4, 4);
  std::memcpy(&b.x, p + 8, 4);
  std::memcpy(&b.y, p + 12, 4);
  std::memcpy(&b.z, p + 16, 4);
  if (magic != kMagic) return corrupt("no block header (magic TBLK)");
  if (flags > 1u) return corrupt(fmt::format("block flags {} are not 0 or 1", flags));
  const bool colors = (flags & 1u) != 0;
  const std::size_t expect = kHeaderBytes + 2 * kFieldBytes + (colors ? kColorBytes : 0);
  if (n != expect) {
    return corrupt(
        fmt::format("block ({}, {}, {}) has {} bytes, expected {}", b.x, b.y, b.z, n, expect));
  }
  if (want && !(b == *want)) {
    return corrupt(fmt::format("block ({}, {}, {}) found where ({}, {}, {}) belongs", b.x, b.y, b.z,
                               want->x, want->y, want->z));
  }
  constexpr std::int32_t kLimit = 1 << 20;  // BlockKey's range
  if (b.x <= -kLimit || b.x >= kLimit || b.y <= -kLimit || b.y >= kLimit || b.z <= -kLimit ||
      b.z >= kLimit) {
    return corrupt(fmt::format("block index ({}, {}, {}) is out of range", b.x, b.y, b.z));
  }
  if (volume.FindId(b) >= 0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("block ({}, {}, {}) is in the volume already", b.x, b.y, b.z));
  }
  for (int i = 0; i < kBlockVoxels; ++i) {
    float t = 0, w = 0;
    std::memcpy(&t, p + kHeaderBytes + 4 * i, 4);
    std::memcpy(&w, p + kHeaderBytes + kFieldBytes + 4 * i, 4);
    if (!(t >= -1.0f && t <= 1.0f) || !(w >= 0.0f && w < 1e30f)) {
      return corrupt(
          fmt::format("block ({}, {}, {}) voxel {}: tsdf {} / weight {} is not a "
                      "distance in [-1, 1] with a finite weight >= 0",
                      b.x, b.y, b.z, i, t, w));
    }
  }
  TsdfBlock& block = volume.AllocateForOverwrite(b);
  std::memcpy(block.tsdf.data(), p + kHeaderBytes, kFieldBytes);
  std::memcpy(block.weight.data(), p + kHeaderBytes + kFieldBytes, kFieldBytes);
  if (colors || volume.has_color()) {
    TsdfColorBlock& c = volume.AllocateColor(b);
    if (colors) {
      std::memcpy(c.data(), p + kHeaderBytes + 2 * kFieldBytes, kColorBytes);
    } else {
      c.fill(Rgb8{});
    }
  }
  return b;
}

}  // namespace telemesh::fusion::internal
