#include "telemesh/fusion/block_swap.hpp"

#include <zstd.h>

#include <algorithm>
#include <cstring>
#include <utility>

#include <fmt/format.h>

#include "telemesh/fusion/band_blocks.hpp"

namespace telemesh::fusion {
namespace {

// A block's bytes before compression: magic, flags (bit 0: colours follow), index, tsdf,
// weight, then the colours.
constexpr std::uint32_t kMagic = 0x4B4C4254;  // "TBLK"
constexpr std::size_t kHeaderBytes = 4 + 4 + 3 * 4;
constexpr std::size_t kFieldBytes = kBlockVoxels * sizeof(float);
constexpr std::size_t kColorBytes = kBlockVoxels * sizeof(Rgb8);
static_assert(sizeof(Rgb8) == 3);

Eigen::Vector3f BlockCentre(BlockIndex b, float voxel_m) {
  const float half = 0.5f * static_cast<float>(kBlockSide - 1);
  return Eigen::Vector3f(static_cast<float>(b.x * kBlockSide) + half,
                         static_cast<float>(b.y * kBlockSide) + half,
                         static_cast<float>(b.z * kBlockSide) + half) *
         voxel_m;
}

}  // namespace

BlockSwap::BlockSwap(std::filesystem::path path, std::FILE* file, int level)
    : path_(std::move(path)), file_(file), level_(level) {}

BlockSwap::BlockSwap(BlockSwap&& other) noexcept
    : path_(std::move(other.path_)),
      file_(std::exchange(other.file_, nullptr)),
      level_(other.level_),
      end_(other.end_),
      index_(std::move(other.index_)) {}

BlockSwap& BlockSwap::operator=(BlockSwap&& other) noexcept {
  if (this != &other) {
    if (file_ != nullptr) std::fclose(file_);
    path_ = std::move(other.path_);
    file_ = std::exchange(other.file_, nullptr);
    level_ = other.level_;
    end_ = other.end_;
    index_ = std::move(other.index_);
  }
  return *this;
}

BlockSwap::~BlockSwap() {
  if (file_ != nullptr) std::fclose(file_);
}

Expected<BlockSwap> BlockSwap::Create(const std::filesystem::path& path, int zstd_level) {
  std::FILE* f = std::fopen(path.c_str(), "w+b");
  if (f == nullptr) {
    return MakeError(ErrorCode::kIo, fmt::format("{}: cannot create the block swap file: {}",
                                                 path.string(), std::strerror(errno)));
  }
  return BlockSwap(path, f, zstd_level);
}

Expected<std::size_t> BlockSwap::SwapOut(TsdfVolume& volume, const Eigen::Vector3f& centre_world,
                                         float radius_m) {
  const float voxel_m = volume.config().voxel_m;
  const bool colors = volume.has_color();
  std::vector<BlockIndex> far;
  for (std::size_t i = 0; i < volume.num_blocks(); ++i) {
    const BlockIndex b = volume.block(i).index;
    if ((BlockCentre(b, voxel_m) - centre_world).norm() > radius_m) far.push_back(b);
  }
  raw_.resize(kHeaderBytes + 2 * kFieldBytes + kColorBytes);
  packed_.resize(ZSTD_compressBound(raw_.size()));
  for (const BlockIndex& b : far) {
    const std::int64_t id = volume.FindId(b);
    const TsdfBlock& block = volume.block(static_cast<std::size_t>(id));
    const std::uint32_t flags = colors ? 1u : 0u;
    std::uint8_t* p = raw_.data();
    std::memcpy(p, &kMagic, 4);
    std::memcpy(p + 4, &flags, 4);
    std::memcpy(p + 8, &b.x, 4);
    std::memcpy(p + 12, &b.y, 4);
    std::memcpy(p + 16, &b.z, 4);
    std::memcpy(p + kHeaderBytes, block.tsdf.data(), kFieldBytes);
    std::memcpy(p + kHeaderBytes + kFieldBytes, block.weight.data(), kFieldBytes);
    std::size_t size = kHeaderBytes + 2 * kFieldBytes;
    if (colors) {
      std::memcpy(p + size, volume.color(static_cast<std::size_t>(id))->data(), kColorBytes);
      size += kColorBytes;
    }
    const std::size_t n = ZSTD_compress(packed_.data(), packed_.size(), raw_.data(), size, level_);
    if (ZSTD_isError(n)) {
      return MakeError(ErrorCode::kInternal,
                       fmt::format("{}: zstd: {}", path_.string(), ZSTD_getErrorName(n)));
    }
    if (std::fseek(file_, static_cast<long>(end_), SEEK_SET) != 0 ||
        std::fwrite(packed_.data(), 1, n, file_) != n) {
      return MakeError(ErrorCode::kIo,
                       fmt::format("{}: cannot write block ({}, {}, {}): {}", path_.string(), b.x,
                                   b.y, b.z, std::strerror(errno)));
    }
    // A block swapped out again supersedes its older copy (whose bytes stay unused).
    index_[BlockKey(b)] = {end_, static_cast<std::uint32_t>(n)};
    end_ += n;
    volume.Remove(b);
  }
  if (!far.empty() && std::fflush(file_) != 0) {
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot write: {}", path_.string(), std::strerror(errno)));
  }
  return far.size();
}

Expected<std::size_t> BlockSwap::SwapIn(TsdfVolume& volume, const Eigen::Vector3f& centre_world,
                                        float radius_m) {
  const float voxel_m = volume.config().voxel_m;
  std::vector<std::uint64_t> near;
  for (const auto& [key, entry] : index_) {
    const BlockIndex b = internal::IndexFromKey(key);
    if ((BlockCentre(b, voxel_m) - centre_world).norm() <= radius_m) near.push_back(key);
  }
  std::sort(near.begin(), near.end());  // file order does not matter; keep loads deterministic
  raw_.resize(kHeaderBytes + 2 * kFieldBytes + kColorBytes);
  for (const std::uint64_t key : near) {
    const Entry e = index_.at(key);
    const BlockIndex want = internal::IndexFromKey(key);
    const auto fail = [&](const std::string& what) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: block ({}, {}, {}) at byte {}: {}", path_.string(), want.x,
                                   want.y, want.z, e.offset, what));
    };
    packed_.resize(e.bytes);
    if (std::fseek(file_, static_cast<long>(e.offset), SEEK_SET) != 0 ||
        std::fread(packed_.data(), 1, e.bytes, file_) != e.bytes) {
      return fail(fmt::format("cannot read {} bytes", e.bytes));
    }
    const unsigned long long content = ZSTD_getFrameContentSize(packed_.data(), packed_.size());
    if (content == ZSTD_CONTENTSIZE_ERROR || content == ZSTD_CONTENTSIZE_UNKNOWN ||
        content > raw_.size()) {
      return fail("not a zstd frame of a block");
    }
    const std::size_t n = ZSTD_decompress(raw_.data(), raw_.size(), packed_.data(), packed_.size());
    if (ZSTD_isError(n)) return fail(fmt::format("zstd: {}", ZSTD_getErrorName(n)));
    std::uint32_t magic = 0, flags = 0;
    BlockIndex b;
    if (n < kHeaderBytes) return fail("too short");
    std::memcpy(&magic, raw_.data(), 4);
    std::memcpy(&flags, raw_.data() + 4, 4);
    std::memcpy(&b.x, raw_.data() + 8, 4);
    std::memcpy(&b.y, raw_.data() + 12, 4);
    std::memcpy(&b.z, raw_.data() + 16, 4);
    const bool colors = (flags & 1u) != 0;
    const std::size_t expect = kHeaderBytes + 2 * kFieldBytes + (colors ? kColorBytes : 0);
    if (magic != kMagic || flags > 1u || n != expect || !(b == want)) {
      return fail("not the block stored there");
    }
    if (volume.FindId(b) >= 0) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("{}: block ({}, {}, {}) is in the volume already: swap it in "
                                   "before integrating near it",
                                   path_.string(), b.x, b.y, b.z));
    }
    TsdfBlock& block = volume.AllocateForOverwrite(b);
    std::memcpy(block.tsdf.data(), raw_.data() + kHeaderBytes, kFieldBytes);
    std::memcpy(block.weight.data(), raw_.data() + kHeaderBytes + kFieldBytes, kFieldBytes);
    if (colors || volume.has_color()) {
      TsdfColorBlock& c = volume.AllocateColor(b);
      if (colors) {
        std::memcpy(c.data(), raw_.data() + kHeaderBytes + 2 * kFieldBytes, kColorBytes);
      } else {
        c.fill(Rgb8{});
      }
    }
    index_.erase(key);
  }
  return near.size();
}

}  // namespace telemesh::fusion
