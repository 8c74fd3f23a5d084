#include "telemesh/fusion/tsdf_volume.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>

#include "telemesh/core/cpu_features.hpp"
#include "telemesh/fusion/band_blocks.hpp"
#include "telemesh/fusion/internal/tsdf_kernel.hpp"

namespace telemesh::fusion {
namespace {

using internal::F4;
using internal::I4;

using internal::HashSlot;
using internal::kEmptyKey;
// What the voxel loop reads and writes.
struct IntegrateJob {
  const internal::View* view;
  const TsdfConfig* config;
  TsdfBlock* const* blocks;       // per listed block
  TsdfColorBlock* const* colors;  // per listed block, or null without colour
  const Rgb8* image;              // the colour image, pixels as the depth's, or null
  bool noise_weight;
};

// The colour running average of Integrate: a = w / (w_old + w) towards the pixel's colour.
inline void MixColor(Rgb8& voxel, Rgb8 c, float a) {
  auto mix = [a](std::uint8_t old, std::uint8_t now) {
    return static_cast<std::uint8_t>(
        static_cast<float>(old) + a * (static_cast<float>(now) - static_cast<float>(old)) + 0.5f);
  };
  voxel = {mix(voxel.r, c.r), mix(voxel.g, c.g), mix(voxel.b, c.b)};
}

// Blocks [b, e) with SSE2 lanes: the running weighted average of the truncated sdf (Curless &
// Levoy 1996, eq. 1-2), the weight saturating at max_weight.
template <bool kAdaptive, bool kRemove>
void IntegrateBlocksSse2(const IntegrateJob& job, std::size_t b, std::size_t e) {
  const TsdfConfig& config = *job.config;
  const float max_w = config.max_weight;
  for (std::size_t i = b; i < e; ++i) {
    TsdfBlock& block = *job.blocks[i];
    TsdfColorBlock* color = job.image != nullptr ? job.colors[i] : nullptr;
    internal::ProjectBlock<kAdaptive>(
        *job.view, internal::BlockCorner(block.index, config.voxel_m), config.voxel_m, config,
        [&](int v, I4 seen, F4 t, F4 d, I4 pixel) {
          F4 w = job.noise_weight ? internal::NoiseWeight4(d) : internal::Splat(1.0f);
          w = internal::Select(seen, w, F4{});
          F4 old_t, old_w;
          std::memcpy(&old_t, block.tsdf.data() + v, sizeof(old_t));
          std::memcpy(&old_w, block.weight.data() + v, sizeof(old_w));
          if constexpr (kRemove) {
            // The running average undone (Curless & Levoy 1996 eq. 1-2 solved for the old
            // values); a voxel left with no weight is unobserved again.
            const F4 rest = old_w - w;
            const I4 kept = seen & (rest > internal::Splat(1e-6f));
            const F4 safe = internal::Select(kept, rest, internal::Splat(1.0f));
            const F4 new_t = internal::Select(kept, (old_t * old_w - t * w) / safe, old_t);
            const F4 new_w = internal::Select(seen, internal::Select(kept, rest, F4{}), old_w);
            std::memcpy(block.tsdf.data() + v, &new_t, sizeof(new_t));
            std::memcpy(block.weight.data() + v, &new_w, sizeof(new_w));
            return;
          }
          const F4 sum = old_w + w;
          const F4 safe = internal::Select(seen, sum, internal::Splat(1.0f));
          const F4 new_t = internal::Select(seen, (old_t * old_w + t * w) / safe, old_t);
          const F4 new_w =
              internal::Select(seen, internal::Min(sum, internal::Splat(max_w)), old_w);
          std::memcpy(block.tsdf.data() + v, &new_t, sizeof(new_t));
          std::memcpy(block.weight.data() + v, &new_w, sizeof(new_w));
          if (color == nullptr) return;
          for (int l = 0; l < internal::kLaneCount; ++l) {
            if (seen[l] == 0) continue;
            MixColor((*color)[static_cast<std::size_t>(v + l)], job.image[pixel[l]], w[l] / sum[l]);
          }
        });
  }
}

#if TELEMESH_TSDF_AVX2
// The same with a row of a block in one AVX2 register (the same operations, so the same values).
template <bool kAdaptive, bool kRemove>
__attribute__((target("avx2"))) void IntegrateBlocksAvx2(const IntegrateJob& job, std::size_t b,
                                                         std::size_t e) {
  const TsdfConfig& config = *job.config;
  const float voxel_m = config.voxel_m;
  const internal::View& view = *job.view;
  const internal::Avx2Camera cam = internal::MakeAvx2Camera(view, voxel_m);
  const Eigen::Vector3f step_y = view.T_cam_world.R.col(1) * voxel_m;
  const Eigen::Vector3f step_z = view.T_cam_world.R.col(2) * voxel_m;
  const __m256 one = _mm256_set1_ps(1.0f), max_w = _mm256_set1_ps(config.max_weight);
  std::array<Eigen::Vector3f, kBlockSide> at_y;
  for (std::size_t i = b; i < e; ++i) {
    TsdfBlock& block = *job.blocks[i];
    TsdfColorBlock* color = job.image != nullptr ? job.colors[i] : nullptr;
    const Eigen::Vector3f origin =
        view.T_cam_world * internal::BlockCorner(block.index, config.voxel_m);
    for (int y = 0; y < kBlockSide; ++y) {
      at_y[static_cast<std::size_t>(y)] = origin + static_cast<float>(y) * step_y;
    }
    for (int z = 0; z < kBlockSide; ++z) {
      const Eigen::Vector3f at_z = static_cast<float>(z) * step_z;
      for (int y = 0; y < kBlockSide; ++y) {
        const int v = (z * kBlockSide + y) * kBlockSide;
        internal::Avx2Row p;
        internal::ProjectRowAvx2<kAdaptive>(cam, at_y[static_cast<std::size_t>(y)] + at_z, config,
                                            p);
        const int seen_bits = _mm256_movemask_ps(p.seen);
        if (seen_bits == 0) continue;
        __m256 w = job.noise_weight ? internal::NoiseWeightAvx2(p.d) : one;
        w = _mm256_and_ps(p.seen, w);
        float* tsdf = block.tsdf.data() + v;
        float* weight = block.weight.data() + v;
        const __m256 old_t = _mm256_loadu_ps(tsdf), old_w = _mm256_loadu_ps(weight);
        if constexpr (kRemove) {
          const __m256 rest = _mm256_sub_ps(old_w, w);
          const __m256 kept =
              _mm256_and_ps(p.seen, _mm256_cmp_ps(rest, _mm256_set1_ps(1e-6f), _CMP_GT_OQ));
          const __m256 safe = _mm256_blendv_ps(one, rest, kept);
          const __m256 new_t = _mm256_div_ps(
              _mm256_sub_ps(_mm256_mul_ps(old_t, old_w), _mm256_mul_ps(p.t, w)), safe);
          _mm256_storeu_ps(tsdf, _mm256_blendv_ps(old_t, new_t, kept));
          _mm256_storeu_ps(weight, _mm256_blendv_ps(old_w, _mm256_and_ps(kept, rest), p.seen));
          continue;
        }
        const __m256 sum = _mm256_add_ps(old_w, w);
        const __m256 safe = _mm256_blendv_ps(one, sum, p.seen);
        const __m256 new_t =
            _mm256_div_ps(_mm256_add_ps(_mm256_mul_ps(old_t, old_w), _mm256_mul_ps(p.t, w)), safe);
        _mm256_storeu_ps(tsdf, _mm256_blendv_ps(old_t, new_t, p.seen));
        _mm256_storeu_ps(weight, _mm256_blendv_ps(old_w, _mm256_min_ps(sum, max_w), p.seen));
        if (color == nullptr) continue;
        alignas(32) std::array<float, 8> wl, sl;
        alignas(32) std::array<std::int32_t, 8> pl;
        _mm256_store_ps(wl.data(), w);
        _mm256_store_ps(sl.data(), sum);
        _mm256_store_si256(reinterpret_cast<__m256i*>(pl.data()), p.pixel);
        for (unsigned bits = static_cast<unsigned>(seen_bits); bits != 0; bits &= bits - 1) {
          const auto l = static_cast<std::size_t>(std::countr_zero(bits));
          MixColor((*color)[static_cast<std::size_t>(v) + l], job.image[pl[l]], wl[l] / sl[l]);
        }
      }
    }
  }
}
#endif

template <bool kAdaptive, bool kRemove>
void IntegrateBlocks(const IntegrateJob& job, bool avx2, std::size_t b, std::size_t e) {
#if TELEMESH_TSDF_AVX2
  if (avx2) {
    IntegrateBlocksAvx2<kAdaptive, kRemove>(job, b, e);
    return;
  }
#endif
  (void)avx2;
  IntegrateBlocksSse2<kAdaptive, kRemove>(job, b, e);
}

}  // namespace

std::uint64_t BlockKey(BlockIndex b) { return internal::PackKey(b.x, b.y, b.z); }

TsdfVolume::TsdfVolume(const TsdfConfig& config) : config_(config) { Rehash(10); }

std::int64_t TsdfVolume::FindId(BlockIndex index) const {
  const std::uint64_t key = BlockKey(index);
  const std::size_t mask = table_keys_.size() - 1;
  for (std::size_t s = HashSlot(key, table_bits_);; s = (s + 1) & mask) {
    if (table_keys_[s] == key) return table_slots_[s];
    if (table_keys_[s] == kEmptyKey) return -1;
  }
}

void TsdfVolume::Rehash(int bits) {
  table_bits_ = bits;
  table_keys_.assign(std::size_t{1} << bits, kEmptyKey);
  table_slots_.assign(std::size_t{1} << bits, 0);
  const std::size_t mask = table_keys_.size() - 1;
  for (std::size_t i = 0; i < num_blocks_; ++i) {
    const std::uint64_t key = BlockKey(block(i).index);
    std::size_t s = HashSlot(key, bits);
    while (table_keys_[s] != kEmptyKey) s = (s + 1) & mask;
    table_keys_[s] = key;
    table_slots_[s] = static_cast<std::uint32_t>(i);
  }
}

std::uint32_t TsdfVolume::FindOrAllocate(std::uint64_t key, bool reset) {
  const std::size_t mask = table_keys_.size() - 1;
  std::size_t s = HashSlot(key, table_bits_);
  for (;; s = (s + 1) & mask) {
    if (table_keys_[s] == key) return table_slots_[s];
    if (table_keys_[s] == kEmptyKey) break;
  }
  const std::size_t id = num_blocks_;
  if (id == slabs_.size() * kSlabBlocks) {
    slabs_.push_back(std::make_unique<TsdfBlock[]>(kSlabBlocks));
    if (has_color()) color_slabs_.push_back(std::make_unique<TsdfColorBlock[]>(kSlabBlocks));
  } else if (id < reset_below_ && reset) {
    // A block from before Clear(): already paged in, its old values cleared.
    TsdfBlock& blk = Block(id);
    blk.tsdf.fill(0.0f);
    blk.weight.fill(0.0f);
    if (has_color()) Color(id).fill(Rgb8{});
  }
  Block(id).index = internal::IndexFromKey(key);
  table_keys_[s] = key;
  table_slots_[s] = static_cast<std::uint32_t>(id);
  ++num_blocks_;
  if (2 * num_blocks_ > table_keys_.size()) Rehash(table_bits_ + 1);
  return static_cast<std::uint32_t>(id);
}

void TsdfVolume::EraseSlot(std::size_t slot) {
  // Backward-shift deletion (Knuth, TAOCP vol. 3, 6.4 Algorithm R): every later key of the probe
  // run whose home slot is not cyclically in (slot, j] moves back into the hole.
  const std::size_t mask = table_keys_.size() - 1;
  std::size_t hole = slot;
  for (std::size_t j = (hole + 1) & mask; table_keys_[j] != kEmptyKey; j = (j + 1) & mask) {
    const std::size_t home = HashSlot(table_keys_[j], table_bits_);
    const bool stays = hole <= j ? (hole < home && home <= j) : (hole < home || home <= j);
    if (stays) continue;
    table_keys_[hole] = table_keys_[j];
    table_slots_[hole] = table_slots_[j];
    hole = j;
  }
  table_keys_[hole] = kEmptyKey;
}

bool TsdfVolume::Remove(BlockIndex index) {
  const std::uint64_t key = BlockKey(index);
  const std::size_t mask = table_keys_.size() - 1;
  std::size_t s = HashSlot(key, table_bits_);
  for (; table_keys_[s] != key; s = (s + 1) & mask) {
    if (table_keys_[s] == kEmptyKey) return false;
  }
  const std::size_t id = table_slots_[s];
  EraseSlot(s);
  const std::size_t last = num_blocks_ - 1;
  if (id != last) {
    Block(id) = Block(last);
    if (color_) Color(id) = Color(last);
    const std::uint64_t moved = BlockKey(Block(id).index);
    std::size_t m = HashSlot(moved, table_bits_);
    while (table_keys_[m] != moved) m = (m + 1) & mask;
    table_slots_[m] = static_cast<std::uint32_t>(id);
  }
  --num_blocks_;
  reset_below_ = std::max(reset_below_, last + 1);  // the last position holds stale values now
  return true;
}

void TsdfVolume::EnableColor() {
  if (color_) return;
  color_ = true;
  for (std::size_t i = 0; i < slabs_.size(); ++i) {
    color_slabs_.push_back(std::make_unique<TsdfColorBlock[]>(kSlabBlocks));
  }
}

TsdfColorBlock& TsdfVolume::AllocateColor(BlockIndex index) {
  EnableColor();
  return Color(FindOrAllocate(BlockKey(index)));
}

void TsdfVolume::Clear() {
  reset_below_ = std::max(reset_below_, num_blocks_);
  num_blocks_ = 0;
  std::fill(table_keys_.begin(), table_keys_.end(), kEmptyKey);
}

std::size_t TsdfVolume::MemoryBytes() const {
  return slabs_.size() * kSlabBlocks * sizeof(TsdfBlock) +
         color_slabs_.size() * kSlabBlocks * sizeof(TsdfColorBlock) +
         table_keys_.size() * (sizeof(std::uint64_t) + sizeof(std::uint32_t)) +
         depth_m_.capacity() * sizeof(float);
}

std::vector<BlockIndex> TsdfVolume::Integrate(const DepthFrameInput& frame, const Parallel& pool) {
  return Fuse(frame, pool, /*remove=*/false);
}

std::vector<BlockIndex> TsdfVolume::Deintegrate(const DepthFrameInput& frame,
                                                const Parallel& pool) {
  return Fuse(frame, pool, /*remove=*/true);
}

std::vector<BlockIndex> TsdfVolume::Fuse(const DepthFrameInput& frame, const Parallel& pool,
                                         bool remove) {
  const DepthImage& depth = *frame.depth;
  const int width = depth.width(), height = depth.height();
  const bool avx2 = TELEMESH_TSDF_AVX2 != 0 && CpuHasAvx2();

  // 1. Depth in metres with the mask folded in, and the blocks the frame's band touches.
  internal::PrepareDepth(frame, config_, pool, avx2, chunk_keys_, depth_m_, keys_);
  const ColorImage* color =
      frame.color && frame.color->width() == width && frame.color->height() == height ? frame.color
                                                                                      : nullptr;
  if (remove) color = nullptr;  // colour averages are not undone
  if (color != nullptr) EnableColor();
  std::vector<BlockIndex> touched;
  touched.reserve(keys_.size());
  ids_.clear();
  for (std::size_t i = 0; i < keys_.size(); ++i) {
    const BlockIndex index = internal::IndexFromKey(keys_[i]);
    if (remove) {
      // Only blocks that exist hold what this frame added (the others were removed or swapped
      // out).
      const std::int64_t id = FindId(index);
      if (id < 0) continue;
      ids_.push_back(static_cast<std::uint32_t>(id));
    } else {
      ids_.push_back(FindOrAllocate(keys_[i]));
    }
    touched.push_back(index);
  }
  // Slab pointers of the listed blocks, resolved once (the slabs do not move during the loop).
  std::vector<TsdfBlock*> blocks(ids_.size());
  std::vector<TsdfColorBlock*> colors(color != nullptr ? ids_.size() : 0);
  for (std::size_t i = 0; i < ids_.size(); ++i) {
    blocks[i] = &Block(ids_[i]);
    if (color != nullptr) colors[i] = &Color(ids_[i]);
  }

  // 2. Projective update of every voxel of those blocks (sdf along the optical axis, as Open3D).
  const internal::View view{PinholeF::From(frame.intrinsics),
                            frame.T_world_cam.Inverse().cast<float>(), depth_m_.data(), width,
                            height};
  const IntegrateJob job{&view,
                         &config_,
                         blocks.data(),
                         colors.data(),
                         color != nullptr ? color->Row(0).data() : nullptr,
                         config_.weighting == TsdfWeighting::kDepthNoise};
  const bool adaptive = config_.truncation_sigmas > 0;
  pool.For(0, static_cast<std::int64_t>(ids_.size()), 4, [&](std::int64_t b, std::int64_t e) {
    const auto bs = static_cast<std::size_t>(b), es = static_cast<std::size_t>(e);
    if (remove) {
      if (adaptive) {
        IntegrateBlocks<true, true>(job, avx2, bs, es);
      } else {
        IntegrateBlocks<false, true>(job, avx2, bs, es);
      }
    } else if (adaptive) {
      IntegrateBlocks<true, false>(job, avx2, bs, es);
    } else {
      IntegrateBlocks<false, false>(job, avx2, bs, es);
    }
  });
  return touched;
}

}  // namespace telemesh::fusion
