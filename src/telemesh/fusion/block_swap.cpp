#include "telemesh/fusion/block_swap.hpp"

#include <algorithm>
#include <cstring>
#include <utility>

#include <fmt/format.h>

#include "telemesh/fusion/band_blocks.hpp"
#include "telemesh/fusion/internal/block_codec.hpp"

namespace telemesh::fusion {
namespace {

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
  std::vector<BlockIndex> far;
  for (std::size_t i = 0; i < volume.num_blocks(); ++i) {
    const BlockIndex b = volume.block(i).index;
    if ((BlockCentre(b, voxel_m) - centre_world).norm() > radius_m) far.push_back(b);
  }
  for (const BlockIndex& b : far) {
    const std::int64_t id = volume.FindId(b);
    auto packed = internal::PackBlock(volume, static_cast<std::size_t>(id), level_, scratch_);
    if (!packed) {
      return MakeError(packed.error().code,
                       fmt::format("{}: {}", path_.string(), packed.error().message));
    }
    const std::size_t n = *packed;
    const std::vector<std::uint8_t>& bytes = scratch_.packed;
    if (std::fseek(file_, static_cast<long>(end_), SEEK_SET) != 0 ||
        std::fwrite(bytes.data(), 1, n, file_) != n) {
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
  for (const std::uint64_t key : near) {
    const Entry e = index_.at(key);
    const BlockIndex want = internal::IndexFromKey(key);
    const auto fail = [&](const std::string& what) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: block ({}, {}, {}) at byte {}: {}", path_.string(), want.x,
                                   want.y, want.z, e.offset, what));
    };
    std::vector<std::uint8_t>& packed = scratch_.packed;
    packed.resize(e.bytes);
    if (std::fseek(file_, static_cast<long>(e.offset), SEEK_SET) != 0 ||
        std::fread(packed.data(), 1, e.bytes, file_) != e.bytes) {
      return fail(fmt::format("cannot read {} bytes", e.bytes));
    }
    auto got = internal::UnpackBlock(packed, want, volume, scratch_);
    if (!got) {
      if (got.error().code == ErrorCode::kInvalidArgument) {
        return MakeError(ErrorCode::kInvalidArgument,
                         fmt::format("{}: {}: swap it in before integrating near it",
                                     path_.string(), got.error().message));
      }
      return fail(got.error().message);
    }
    index_.erase(key);
  }
  return near.size();
}

Status BlockSwap::ForEachStored(
    const std::function<Status(std::span<const std::uint8_t> packed)>& visit) {
  std::vector<std::pair<std::uint64_t, Entry>> entries(index_.begin(), index_.end());
  std::sort(entries.begin(), entries.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<std::uint8_t> packed;
  for (const auto& [key, e] : entries) {
    packed.resize(e.bytes);
    if (std::fseek(file_, static_cast<long>(e.offset), SEEK_SET) != 0 ||
        std::fread(packed.data(), 1, e.bytes, file_) != e.bytes) {
      return MakeError(ErrorCode::kIo, fmt::format("{}: cannot read {} bytes at byte {}",
                                                   path_.string(), e.bytes, e.offset));
    }
    TELEMESH_RETURN_IF_ERROR(visit(packed));
  }
  return {};
}

}  // namespace telemesh::fusion
