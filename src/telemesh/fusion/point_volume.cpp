#include "telemesh/fusion/point_volume.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>

#include "telemesh/core/cpu_features.hpp"

namespace telemesh::fusion {
namespace {

int FloorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// std::floor for |t| < 2^31, as a truncation and one compare (std::floor is a slow sequence
// without SSE4.1): the nearest voxel of each point, exactly as floor(t) gives it.
inline int FloorToInt(float t) {
  const int i = static_cast<int>(t);
  return i - (static_cast<float>(i) > t ? 1 : 0);
}

// A block-aligned dense box of voxels: voxel (i, j, k) of the box is global voxel origin + (i, j,
// k).
struct DenseBox {
  int ox = 0, oy = 0, oz = 0;
  int nx = 0, ny = 0, nz = 0;
  std::size_t size() const {
    return static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny) *
           static_cast<std::size_t>(nz);
  }
  std::size_t Index(int i, int j, int k) const {
    return (static_cast<std::size_t>(k) * static_cast<std::size_t>(ny) +
            static_cast<std::size_t>(j)) *
               static_cast<std::size_t>(nx) +
           static_cast<std::size_t>(i);
  }
};

// The box around `points`, or the crop box when there is one (its points are the ones used).
Expected<DenseBox> BoxAround(std::span<const Eigen::Vector3f> points, float voxel_m, int margin,
                             const CropBox* crop) {
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = Eigen::Vector3f::Constant(std::numeric_limits<float>::lowest());
  if (crop != nullptr) {
    if (!crop->lo.allFinite() || !crop->hi.allFinite() ||
        (crop->hi.array() < crop->lo.array()).any()) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("point volume: the crop box ({}, {}, {}) - ({}, {}, {}) is empty "
                      "or not finite",
                      crop->lo.x(), crop->lo.y(), crop->lo.z(), crop->hi.x(), crop->hi.y(),
                      crop->hi.z()));
    }
    lo = crop->lo;
    hi = crop->hi;
    points = {};
  }
  for (std::size_t n = 0; n < points.size(); ++n) {
    const Eigen::Vector3f& p = points[n];
    if (!p.allFinite()) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("point volume: point {} is not finite ({}, {}, {})", n, p.x(), p.y(), p.z()));
    }
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const float extent = (hi - lo).maxCoeff() / voxel_m;
  if (extent > 1e6f) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("point volume: the points span {:.1f} m, too wide for {} m voxels",
                                 (hi - lo).maxCoeff(), voxel_m));
  }
  DenseBox box;
  const auto axis = [&](float a, float b, int& origin, int& n) {
    const int first = static_cast<int>(std::floor(a / voxel_m + 0.5f)) - margin;
    const int last = static_cast<int>(std::floor(b / voxel_m + 0.5f)) + margin;
    origin = FloorDiv(first, kBlockSide) * kBlockSide;
    n = (FloorDiv(last, kBlockSide) + 1) * kBlockSide - origin;
  };
  axis(lo.x(), hi.x(), box.ox, box.nx);
  axis(lo.y(), hi.y(), box.oy, box.ny);
  axis(lo.z(), hi.z(), box.oz, box.nz);
  const auto voxels = static_cast<std::int64_t>(box.size());
  if (voxels > kMaxDenseVoxels) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("point volume: the points' box is {}x{}x{} voxels of {} m ({:.2f} x "
                    "{:.2f} x {:.2f} m), more than the {} voxels allowed; use a larger "
                    "voxel or crop the points",
                    box.nx, box.ny, box.nz, voxel_m, hi.x() - lo.x(), hi.y() - lo.y(),
                    hi.z() - lo.z(), kMaxDenseVoxels));
  }
  return box;
}

// One [1 2 1]/4 pass along axis `a` (0 x, 1 y, 2 z) from `in` to `out`; the box's outer layer is
// treated as zero beyond. Slabs of z run in parallel; each row's interior is branch-free.
void BlurAxis(const DenseBox& box, const std::vector<float>& in, std::vector<float>& out, int a,
              const Parallel& pool) {
  const std::ptrdiff_t stride =
      a == 0 ? 1 : (a == 1 ? box.nx : static_cast<std::ptrdiff_t>(box.nx) * box.ny);
  const int n = a == 0 ? box.nx : (a == 1 ? box.ny : box.nz);
  pool.For(0, box.nz, 2, [&](std::int64_t k0, std::int64_t k1) {
    for (auto k = static_cast<int>(k0); k < static_cast<int>(k1); ++k) {
      for (int j = 0; j < box.ny; ++j) {
        const std::size_t row = box.Index(0, j, k);
        const float* src = in.data() + row;
        float* dst = out.data() + row;
        // Along y or z a whole row shares one position c on the axis: both neighbours exist
        // unless c is at the box's border.
        if (a != 0) {
          const int c = a == 1 ? j : k;
          const float* prev = c > 0 ? src - stride : nullptr;
          const float* next = c + 1 < n ? src + stride : nullptr;
          if (prev != nullptr && next != nullptr) {
            for (int i = 0; i < box.nx; ++i)
              dst[i] = 0.25f * prev[i] + 0.5f * src[i] + 0.25f * next[i];
          } else {
            for (int i = 0; i < box.nx; ++i)
              dst[i] =
                  0.5f * src[i] + 0.25f * (prev ? prev[i] : 0.0f) + 0.25f * (next ? next[i] : 0.0f);
          }
          continue;
        }
        const int nx = box.nx;
        dst[0] = 0.5f * src[0] + 0.25f * (nx > 1 ? src[1] : 0.0f);
        for (int i = 1; i + 1 < nx; ++i)
          dst[i] = 0.25f * src[i - 1] + 0.5f * src[i] + 0.25f * src[i + 1];
        if (nx > 1) dst[nx - 1] = 0.25f * src[nx - 2] + 0.5f * src[nx - 1];
      }
    }
  });
}

// Copies every block of the box in which `active(index)` holds for some voxel into the volume,
// with tsdf from `tsdf(index)` and weight from `weight(index)`.
template <typename Active, typename Tsdf, typename Weight>
std::vector<BlockIndex> CopyBlocks(const DenseBox& box, TsdfVolume& volume, Active active,
                                   Tsdf tsdf, Weight weight) {
  std::vector<BlockIndex> written;
  for (int bz = 0; bz < box.nz / kBlockSide; ++bz) {
    for (int by = 0; by < box.ny / kBlockSide; ++by) {
      for (int bx = 0; bx < box.nx / kBlockSide; ++bx) {
        bool any = false;
        for (int z = 0; z < kBlockSide && !any; ++z) {
          for (int y = 0; y < kBlockSide && !any; ++y) {
            const std::size_t row =
                box.Index(bx * kBlockSide, by * kBlockSide + y, bz * kBlockSide + z);
            for (int x = 0; x < kBlockSide; ++x) {
              if (active(row + static_cast<std::size_t>(x))) {
                any = true;
                break;
              }
            }
          }
        }
        if (!any) continue;
        const BlockIndex b{box.ox / kBlockSide + bx, box.oy / kBlockSide + by,
                           box.oz / kBlockSide + bz};
        TsdfBlock& block = volume.Allocate(b);
        for (int z = 0; z < kBlockSide; ++z) {
          for (int y = 0; y < kBlockSide; ++y) {
            const std::size_t row =
                box.Index(bx * kBlockSide, by * kBlockSide + y, bz * kBlockSide + z);
            for (int x = 0; x < kBlockSide; ++x) {
              const auto v = static_cast<std::size_t>((z * kBlockSide + y) * kBlockSide + x);
              block.tsdf[v] = tsdf(row + static_cast<std::size_t>(x));
              block.weight[v] = weight(row + static_cast<std::size_t>(x));
            }
          }
        }
        written.push_back(b);
      }
    }
  }
  std::sort(written.begin(), written.end());
  return written;
}

// One blur pass (see BuildOccupancyVolume), in integers: occupancy 0/1 blurred by [1 2 1] per axis
// sums to 0..64 in a byte, and tsdf = iso - sum / 64 is exactly what the float kernel gives.
//
// 1. Every point sets its voxel's byte in a grid of the box laid out block by block (512 bytes
//    per 8^3 block) and its block's flag (VoxelMarker): in parallel, with relaxed atomic byte
//    stores (all store 1). The grid and the flags are all zero between calls: only what was set
//    is cleared again.
// 2. The candidates are the flagged blocks and the neighbours their voxels reach; each one gathers
//    its 10^3 neighbourhood and blurs it, in parallel, and a block whose sums are all zero is
//    dropped.
// 3. The surviving blocks are allocated (serially: the volume's index) and written in parallel.

// Step 1 for one point. Copied into each chunk's loop: its members are then locals, which a byte
// store cannot alias (values reached through references would be reloaded after every store).
// Grows the byte grid and the block flags to the box (new entries zero, as all are between calls).
void PrepareGrid(const DenseBox& box, PointVolumeScratch& scratch) {
  const std::size_t num_blocks = box.size() / static_cast<std::size_t>(kBlockVoxels);
  if (scratch.occupied.size() < box.size()) scratch.occupied.resize(box.size(), 0);
  if (scratch.block_flag.size() < num_blocks) scratch.block_flag.resize(num_blocks, 0);
}

class VoxelMarker {
 public:
  VoxelMarker(const DenseBox& box, float inv_voxel, const CropBox* crop,
              PointVolumeScratch& scratch)
      : inv_(inv_voxel),
        ox_(box.ox),
        oy_(box.oy),
        oz_(box.oz),
        nbx_(box.nx / kBlockSide),
        nby_(box.ny / kBlockSide) {
    PrepareGrid(box, scratch);
    grid_ = scratch.occupied.data();
    flag_ = scratch.block_flag.data();
    if (crop != nullptr) {
      lx_ = crop->lo.x(), ly_ = crop->lo.y(), lz_ = crop->lo.z();
      hx_ = crop->hi.x(), hy_ = crop->hi.y(), hz_ = crop->hi.z();
    }
  }
  // 1 if the point is inside the crop box (and marked), else 0.
  int Mark(float x, float y, float z) const {
    // Written so that a NaN coordinate fails too.
    if (!(x >= lx_ && y >= ly_ && z >= lz_ && x <= hx_ && y <= hy_ && z <= hz_)) return 0;
    // Box voxel (i, j, k) >= 0; the box's margin keeps its 27 neighbours inside the box.
    const int i = FloorToInt(x * inv_ + 0.5f) - ox_;
    const int j = FloorToInt(y * inv_ + 0.5f) - oy_;
    const int k = FloorToInt(z * inv_ + 0.5f) - oz_;
    const auto b = static_cast<std::size_t>(((k >> 3) * nby_ + (j >> 3)) * nbx_ + (i >> 3));
    std::uint8_t& byte = grid_[b * static_cast<std::size_t>(kBlockVoxels) +
                               static_cast<std::size_t>((((k & 7) * 8) + (j & 7)) * 8 + (i & 7))];
    // Most points share a voxel with the one before: a load, and a store only when new.
    if (byte == 0) {
      std::atomic_ref<std::uint8_t>(byte).store(1, std::memory_order_relaxed);
      if (flag_[b] == 0)
        std::atomic_ref<std::uint8_t>(flag_[b]).store(1, std::memory_order_relaxed);
    }
    return 1;
  }

 private:
  float lx_ = std::numeric_limits<float>::lowest(), ly_ = lx_, lz_ = lx_;
  float hx_ = std::numeric_limits<float>::max(), hy_ = hx_, hz_ = hx_;
  float inv_;
  int ox_, oy_, oz_, nbx_, nby_;
  std::uint8_t* grid_ = nullptr;
  std::uint8_t* flag_ = nullptr;
};

std::size_t MarkPoints(std::span<const Eigen::Vector3f> points, const VoxelMarker& marker,
                       const Parallel& pool) {
  return static_cast<std::size_t>(pool.Reduce(
      0, static_cast<std::int64_t>(points.size()), 8192, std::int64_t{0},
      [&](std::int64_t n0, std::int64_t n1, std::int64_t used) {
        const VoxelMarker m = marker;
        const Eigen::Vector3f* const p = points.data();
        for (auto n = n0; n < n1; ++n) used += m.Mark(p[n].x(), p[n].y(), p[n].z());
        return used;
      },
      [](std::int64_t a, std::int64_t b) { return a + b; }));
}

// Step 3's block writes, per volume type: a TsdfVolume voxel gets the level and weight 1, a
// FrameTsdf voxel the level (every value observed).
void StartBlocks(TsdfVolume&, std::size_t) {}
void StartBlocks(FrameTsdf& volume, std::size_t n) { volume.Reset(n); }
void* NewBlock(TsdfVolume& volume, BlockIndex index) { return &volume.AllocateForOverwrite(index); }
void* NewBlock(FrameTsdf& volume, BlockIndex index) { return &volume.AddBlock(index); }
void WriteBlock(TsdfVolume&, void* block, const std::uint8_t* sums, const float* level) {
  TsdfBlock& b = *static_cast<TsdfBlock*>(block);
  for (std::size_t v = 0; v < static_cast<std::size_t>(kBlockVoxels); ++v)
    b.tsdf[v] = level[sums[v]];
  b.weight.fill(1.0f);
}
void WriteBlock(FrameTsdf&, void* block, const std::uint8_t* sums, const float* level) {
  float* tsdf = static_cast<FrameTsdfBlock*>(block)->tsdf.data();
  for (std::size_t v = 0; v < static_cast<std::size_t>(kBlockVoxels); ++v) tsdf[v] = level[sums[v]];
}

// Steps 2 and 3, after marking.
template <typename Volume>
std::vector<BlockIndex> FinishOnePass(const DenseBox& box, float iso, Volume& volume,
                                      PointVolumeScratch& scratch, const Parallel& pool) {
  constexpr int kB = kBlockSide;
  constexpr auto kVoxels = static_cast<std::size_t>(kBlockVoxels);
  const int nbx = box.nx / kB, nby = box.ny / kB, nbz = box.nz / kB;
  std::uint8_t* const occ = scratch.occupied.data();
  std::uint8_t* const marked = scratch.block_flag.data();
  // Candidates: each flagged block and the neighbours its occupied voxels reach (by the extent of
  // its voxels: a voxel on the block's +x face reaches the +x neighbour), each once (flag bit 2).
  std::vector<std::int32_t>& candidates = scratch.candidates;
  candidates.clear();
  for (int bz = 0; bz < nbz; ++bz) {
    for (int by = 0; by < nby; ++by) {
      for (int bx = 0; bx < nbx; ++bx) {
        const auto b = static_cast<std::size_t>((bz * nby + by) * nbx + bx);
        if ((marked[b] & 1) == 0) continue;
        // The extent of the occupied voxels: rows (y, z) of 8 bytes, x from the row's bits.
        int x_lo = kB, x_hi = -1, y_lo = kB, y_hi = -1, z_lo = kB, z_hi = -1;
        const std::uint8_t* g = occ + b * kVoxels;
        for (int r = 0; r < kB * kB; ++r) {
          std::uint64_t row;
          std::memcpy(&row, g + r * kB, sizeof(row));
          if (row == 0) continue;
          const int y = r & 7, z = r >> 3;
          y_lo = std::min(y_lo, y);
          y_hi = std::max(y_hi, y);
          z_lo = std::min(z_lo, z);
          z_hi = std::max(z_hi, z);
          // Bytes are 0 or 1: byte x is bit 8 x (little-endian).
          x_lo = std::min(x_lo, std::countr_zero(row) >> 3);
          x_hi = std::max(x_hi, 7 - (std::countl_zero(row) >> 3));
        }
        const int sx0 = bx - (x_lo == 0 ? 1 : 0), sx1 = bx + (x_hi == kB - 1 ? 1 : 0);
        const int sy0 = by - (y_lo == 0 ? 1 : 0), sy1 = by + (y_hi == kB - 1 ? 1 : 0);
        const int sz0 = bz - (z_lo == 0 ? 1 : 0), sz1 = bz + (z_hi == kB - 1 ? 1 : 0);
        for (int sz = std::max(sz0, 0); sz <= std::min(sz1, nbz - 1); ++sz) {
          for (int sy = std::max(sy0, 0); sy <= std::min(sy1, nby - 1); ++sy) {
            for (int sx = std::max(sx0, 0); sx <= std::min(sx1, nbx - 1); ++sx) {
              const auto c = static_cast<std::size_t>((sz * nby + sy) * nbx + sx);
              if ((marked[c] & 2) != 0) continue;
              marked[c] |= 2;
              candidates.push_back(static_cast<std::int32_t>(c));
            }
          }
        }
      }
    }
  }
  std::sort(candidates.begin(), candidates.end());
  const std::size_t num_candidates = candidates.size();
  std::vector<std::uint8_t>& sums = scratch.sums;
  if (sums.size() < num_candidates * kVoxels) sums.resize(num_candidates * kVoxels);
  std::vector<std::uint8_t>& nonzero = scratch.nonzero;
  nonzero.assign(num_candidates, 0);
  pool.For(0, static_cast<std::int64_t>(num_candidates), 8, [&](std::int64_t c0, std::int64_t c1) {
    static_assert(std::endian::native == std::endian::little, "rows are read as 64-bit words");
    // A row of 8 voxels is a 64-bit word, byte x at bits 8 x (little-endian), and every pass
    // adds bytes within words: the sums (at most 4, 16, then 64) never carry into the next byte.
    // rows[z][y] covers z, y in [-1, 8] around the block; the x pass folds in the neighbouring
    // blocks' end bytes.
    std::uint64_t px[10][10];
    std::uint64_t py[10][8];
    for (auto c = static_cast<std::size_t>(c0); c < static_cast<std::size_t>(c1); ++c) {
      const int b = candidates[c];
      const int bx = b % nbx, by = (b / nbx) % nby, bz = b / (nbx * nby);
      for (int z = 0; z < 10; ++z) {
        const int gz = bz * kB + z - 1;  // box voxel
        for (int y = 0; y < 10; ++y) {
          const int gy = by * kB + y - 1;
          if (gz < 0 || gy < 0 || gz >= box.nz || gy >= box.ny) {
            px[z][y] = 0;
            continue;
          }
          const std::size_t block_row =
              static_cast<std::size_t>(((gz >> 3) * nby + (gy >> 3)) * nbx + bx);
          const std::uint8_t* row =
              occ + block_row * kVoxels + static_cast<std::size_t>(((gz & 7) * kB + (gy & 7)) * kB);
          std::uint64_t r;
          std::memcpy(&r, row, sizeof(r));
          const std::uint64_t left = bx > 0 ? row[-static_cast<std::ptrdiff_t>(kVoxels) + 7] : 0;
          const std::uint64_t right = bx + 1 < nbx ? row[kVoxels] : 0;
          px[z][y] = ((r << 8) | left) + 2 * r + ((r >> 8) | (right << 56));
        }
      }
      for (int z = 0; z < 10; ++z)
        for (int y = 0; y < 8; ++y) py[z][y] = px[z][y] + 2 * px[z][y + 1] + px[z][y + 2];
      std::uint8_t* out = sums.data() + c * kVoxels;
      std::uint64_t any = 0;
      for (int z = 0; z < 8; ++z) {
        for (int y = 0; y < 8; ++y) {
          const std::uint64_t v = py[z][y] + 2 * py[z + 1][y] + py[z + 2][y];
          std::memcpy(out + (z * kB + y) * kB, &v, sizeof(v));
          any |= v;
        }
      }
      nonzero[c] = any != 0 ? 1 : 0;
    }
  });
  // The grid cleared again, and the blocks with a non-zero sum written.
  std::vector<BlockIndex> written;
  std::vector<std::int32_t>& source = scratch.block_source;
  source.clear();
  written.reserve(num_candidates);
  for (std::size_t c = 0; c < num_candidates; ++c) {
    const int b = candidates[c];
    if ((marked[b] & 1) != 0) std::memset(occ + static_cast<std::size_t>(b) * kVoxels, 0, kVoxels);
    marked[b] = 0;
    if (nonzero[c] == 0) continue;
    written.push_back(
        {box.ox / kB + b % nbx, box.oy / kB + (b / nbx) % nby, box.oz / kB + b / (nbx * nby)});
    source.push_back(static_cast<std::int32_t>(c));
  }
  std::vector<void*>& blocks = scratch.blocks;
  blocks.resize(written.size());
  StartBlocks(volume, written.size());
  for (std::size_t s = 0; s < written.size(); ++s) blocks[s] = NewBlock(volume, written[s]);
  // tsdf = iso - sum / 64 (exact: sum / 64 is a float without rounding).
  float level[65];
  for (int v = 0; v <= 64; ++v)
    level[v] = std::clamp(iso - static_cast<float>(v) / 64.0f, -1.0f, 1.0f);
  pool.For(0, static_cast<std::int64_t>(blocks.size()), 8, [&](std::int64_t s0, std::int64_t s1) {
    for (auto s = static_cast<std::size_t>(s0); s < static_cast<std::size_t>(s1); ++s) {
      WriteBlock(volume, blocks[s], sums.data() + static_cast<std::size_t>(source[s]) * kVoxels,
                 level);
    }
  });
  std::sort(written.begin(), written.end());
  return written;
}

}  // namespace

Expected<std::vector<BlockIndex>> BuildOccupancyVolume(std::span<const Eigen::Vector3f> points,
                                                       const OccupancyConfig& config,
                                                       TsdfVolume& volume,
                                                       PointVolumeScratch& scratch,
                                                       const Parallel& pool, const CropBox* crop) {
  volume.Clear();
  scratch.points_used = 0;
  if (points.empty()) return std::vector<BlockIndex>{};
  const float voxel = volume.config().voxel_m;
  TELEMESH_ASSIGN_OR_RETURN(DenseBox box,
                            BoxAround(points, voxel, config.smoothing_passes + 2, crop));
  if (config.smoothing_passes == 1) {
    const VoxelMarker marker(box, 1.0f / voxel, crop, scratch);
    scratch.points_used = MarkPoints(points, marker, pool);
    return FinishOnePass(box, config.iso, volume, scratch, pool);
  }
  std::vector<float>& f = scratch.field;
  std::vector<float>& tmp = scratch.weight_or_dist;
  f.assign(box.size(), 0.0f);
  const float inv = 1.0f / voxel;
  for (const Eigen::Vector3f& p : points) {
    if (crop != nullptr &&
        !((p.array() >= crop->lo.array()).all() && (p.array() <= crop->hi.array()).all())) {
      continue;
    }
    ++scratch.points_used;
    const int i = FloorToInt(p.x() * inv + 0.5f) - box.ox;
    const int j = FloorToInt(p.y() * inv + 0.5f) - box.oy;
    const int k = FloorToInt(p.z() * inv + 0.5f) - box.oz;
    f[box.Index(i, j, k)] = 1.0f;
  }
  if (config.smoothing_passes > 0) {
    tmp.resize(box.size());
    for (int pass = 0; pass < config.smoothing_passes; ++pass) {
      BlurAxis(box, f, tmp, 0, pool);
      BlurAxis(box, tmp, f, 1, pool);
      BlurAxis(box, f, tmp, 2, pool);
      f.swap(tmp);
    }
  }
  const float iso = config.iso;
  if (config.smoothing_passes == 0) {
    // Raw occupancy has no support around occupied voxels: activate the blocks next to them too,
    // through a one-voxel dilation into the second buffer.
    tmp.assign(box.size(), 0.0f);
    for (int k = 1; k + 1 < box.nz; ++k) {
      for (int j = 1; j + 1 < box.ny; ++j) {
        for (int i = 1; i + 1 < box.nx; ++i) {
          if (f[box.Index(i, j, k)] <= 0) continue;
          for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dx = -1; dx <= 1; ++dx) tmp[box.Index(i + dx, j + dy, k + dz)] = 1.0f;
        }
      }
    }
    return CopyBlocks(
        box, volume, [&](std::size_t idx) { return tmp[idx] > 0; },
        [&](std::size_t idx) { return std::clamp(iso - f[idx], -1.0f, 1.0f); },
        [](std::size_t) { return 1.0f; });
  }
  return CopyBlocks(
      box, volume, [&](std::size_t idx) { return f[idx] > 0; },
      [&](std::size_t idx) { return std::clamp(iso - f[idx], -1.0f, 1.0f); },
      [](std::size_t) { return 1.0f; });
}

namespace {

// A view's pixel box, clipped to its image.
void ViewBox(const OccupancyView& view, int& x0, int& y0, int& x1, int& y1) {
  const int w = view.depth->width(), h = view.depth->height();
  if (view.x1 <= view.x0 || view.y1 <= view.y0) {
    x0 = y0 = 0;
    x1 = w;
    y1 = h;
    return;
  }
  x0 = std::clamp(view.x0, 0, w);
  x1 = std::clamp(view.x1, 0, w);
  y0 = std::clamp(view.y0, 0, h);
  y1 = std::clamp(view.y1, 0, h);
}

// Calls point(x, y, z) with the world position of every valid pixel of `view`'s rows [r0, r1)
// of its box, as the capture pipeline back-projects them (per-column and per-row ray slopes).
template <typename Point>
void ForEachViewPoint(const OccupancyView& view, const float* ray_x, const float* ray_y, int x0,
                      int x1, int r0, int r1, Point&& point) {
  const DepthImage& depth = *view.depth;
  const Eigen::Matrix3f R = view.T_world_cam.R.cast<float>();
  const Eigen::Vector3f t = view.T_world_cam.t.cast<float>();
  const float to_m = 1.0f / depth.units_per_m;
  for (int y = r0; y < r1; ++y) {
    const std::uint16_t* d = depth.raw.Row(y).data();
    const std::uint8_t* m = view.mask != nullptr ? view.mask->Row(y).data() : nullptr;
    const float ry = ray_y[y];
    for (int x = x0; x < x1; ++x) {
      if (d[x] == 0 || (m != nullptr && m[x] == 0)) continue;
      const float z = static_cast<float>(d[x]) * to_m;
      const Eigen::Vector3f pc(ray_x[x] * z, ry * z, z);
      const Eigen::Vector3f pw = R * pc;
      const Eigen::Vector3f p = pw + t;
      point(p.x(), p.y(), p.z());
    }
  }
}

// Marking a view's pixels, eight at a time. A pixel's voxel coordinates are d * (column[x] +
// row[y]) + origin: the ray table, rotation, metres per depth unit and 1 / voxel folded into
// per-column and per-row vectors, so a pixel costs a multiply-add per axis. Inside the crop box
// every coordinate is at least the box's margin, so truncation is the floor.
struct ViewMarking {
  std::uint8_t* grid;
  std::uint8_t* flag;
  int nbx, nby;
  Eigen::Vector3f t, lo, hi;  // voxel coordinates of the camera centre and of the crop box
  const float* column_x;
  const float* column_y;
  const float* column_z;
  const Eigen::Vector3f* row_dir;
  const std::uint16_t* raw;
  const std::uint8_t* mask;  // may be null
  std::size_t width;
};

ViewMarking PrepareViewMarking(const OccupancyView& view, const DenseBox& box, const CropBox& crop,
                               float inv_voxel, PointVolumeScratch& scratch) {
  const DepthImage& depth = *view.depth;
  const PinholeF k = PinholeF::From(view.intrinsics);
  const Eigen::Matrix3f R = view.T_world_cam.R.cast<float>() * (inv_voxel / depth.units_per_m);
  const Eigen::Vector3f origin(static_cast<float>(box.ox), static_cast<float>(box.oy),
                               static_cast<float>(box.oz));
  const Eigen::Vector3f half = Eigen::Vector3f::Constant(0.5f);
  const auto w = static_cast<std::size_t>(depth.width());
  const auto h = static_cast<std::size_t>(depth.height());
  // Padded to whole groups: the last group of a row reads up to 7 columns past its end.
  for (std::vector<float>* c : {&scratch.column_x, &scratch.column_y, &scratch.column_z})
    c->assign(w + 8, 0.0f);
  scratch.row_dir.resize(h);
  for (std::size_t x = 0; x < w; ++x) {
    const float rx = (static_cast<float>(x) - k.cx) / k.fx;
    scratch.column_x[x] = R(0, 0) * rx;
    scratch.column_y[x] = R(1, 0) * rx;
    scratch.column_z[x] = R(2, 0) * rx;
  }
  for (std::size_t y = 0; y < h; ++y) {
    const float ry = (static_cast<float>(y) - k.cy) / k.fy;
    scratch.row_dir[y] = R.col(1) * ry + R.col(2);
  }
  return {.grid = scratch.occupied.data(),
          .flag = scratch.block_flag.data(),
          .nbx = box.nx / kBlockSide,
          .nby = box.ny / kBlockSide,
          .t = view.T_world_cam.t.cast<float>() * inv_voxel + half - origin,
          .lo = crop.lo * inv_voxel + half - origin,
          .hi = crop.hi * inv_voxel + half - origin,
          .column_x = scratch.column_x.data(),
          .column_y = scratch.column_y.data(),
          .column_z = scratch.column_z.data(),
          .row_dir = scratch.row_dir.data(),
          .raw = depth.raw.data(),
          .mask = view.mask != nullptr ? view.mask->data() : nullptr,
          .width = w};
}

// Eight lanes (GCC/clang vector extensions): one AVX2 register, or two SSE2 ones in the baseline
// build. Only used inside MarkViewRows's body, never across a call (their ABI differs by ISA).
using F8 = float __attribute__((vector_size(32)));
using I8 = std::int32_t __attribute__((vector_size(32)));
using U16x8 = std::uint16_t __attribute__((vector_size(16)));
using U8x8 = std::uint8_t __attribute__((vector_size(8)));

// Rows [r0, r1), columns [x0, x1) of a view; returns the pixels inside the crop box. Inlined
// into a baseline and an AVX2 copy (MarkViewRows picks one per CPU).
[[gnu::always_inline]] inline std::int64_t MarkViewRowsBody(const ViewMarking& p, int x0, int x1,
                                                            int r0, int r1) {
  // Locals only: a byte store may alias anything, so values reached through `p` would be
  // reloaded after every store.
  std::uint8_t* const grid = p.grid;
  std::uint8_t* const flag = p.flag;
  const F8 tx = F8{} + p.t.x(), ty = F8{} + p.t.y(), tz = F8{} + p.t.z();
  const F8 lx = F8{} + p.lo.x(), ly = F8{} + p.lo.y(), lz = F8{} + p.lo.z();
  const F8 hx = F8{} + p.hi.x(), hy = F8{} + p.hi.y(), hz = F8{} + p.hi.z();
  const I8 nbx = I8{} + p.nbx, nby = I8{} + p.nby;
  const float* const cx = p.column_x;
  const float* const cy = p.column_y;
  const float* const cz = p.column_z;
  const std::uint16_t* const raw = p.raw;
  const std::uint8_t* const mask = p.mask;
  const std::size_t width = p.width;
  I8 used{};
  for (int y = r0; y < r1; ++y) {
    const std::uint16_t* d = raw + static_cast<std::size_t>(y) * width;
    const std::uint8_t* m = mask != nullptr ? mask + static_cast<std::size_t>(y) * width : nullptr;
    const Eigen::Vector3f& row = p.row_dir[y];
    const F8 rx = F8{} + row.x(), ry = F8{} + row.y(), rz = F8{} + row.z();
    for (int x = x0; x < x1; x += 8) {
      U16x8 dv{};
      U8x8 mv{};
      if (x + 8 <= x1) {
        std::memcpy(&dv, d + x, sizeof(dv));
        if (m != nullptr) std::memcpy(&mv, m + x, sizeof(mv));
      } else {
        for (int l = 0; x + l < x1; ++l) {
          dv[l] = d[x + l];
          if (m != nullptr) mv[l] = m[x + l];
        }
      }
      std::uint64_t any_depth[2], any_mask;
      std::memcpy(any_depth, &dv, sizeof(dv));
      std::memcpy(&any_mask, &mv, sizeof(mv));
      if ((any_depth[0] | any_depth[1]) == 0) continue;  // holes, the gated background
      if (m != nullptr && any_mask == 0) continue;
      const I8 depth = __builtin_convertvector(dv, I8);
      I8 keep = depth != 0;
      if (m != nullptr) keep &= __builtin_convertvector(mv, I8) != 0;
      F8 ax, ay, az;
      std::memcpy(&ax, cx + x, sizeof(ax));
      std::memcpy(&ay, cy + x, sizeof(ay));
      std::memcpy(&az, cz + x, sizeof(az));
      const F8 z = __builtin_convertvector(depth, F8);
      const F8 vx = z * (ax + rx) + tx;
      const F8 vy = z * (ay + ry) + ty;
      const F8 vz = z * (az + rz) + tz;
      const I8 inside =
          keep & (vx >= lx) & (vy >= ly) & (vz >= lz) & (vx <= hx) & (vy <= hy) & (vz <= hz);
      used -= inside;
      // Lanes outside read voxel 0 of the box (always in range) and are skipped.
      const I8 i = __builtin_convertvector(vx, I8) & inside;
      const I8 j = __builtin_convertvector(vy, I8) & inside;
      const I8 k = __builtin_convertvector(vz, I8) & inside;
      const I8 block = ((k >> 3) * nby + (j >> 3)) * nbx + (i >> 3);
      const I8 at = (block << 9) | ((k & 7) << 6) | ((j & 7) << 3) | (i & 7);
      for (int l = 0; l < 8; ++l) {
        if (inside[l] == 0) continue;
        std::uint8_t& byte = grid[static_cast<std::uint32_t>(at[l])];
        // Most points share a voxel with the one before: a load, and a store only when new.
        if (byte != 0) continue;
        std::atomic_ref<std::uint8_t>(byte).store(1, std::memory_order_relaxed);
        std::uint8_t& b = flag[static_cast<std::uint32_t>(block[l])];
        if (b == 0) std::atomic_ref<std::uint8_t>(b).store(1, std::memory_order_relaxed);
      }
    }
  }
  std::int64_t total = 0;
  for (int l = 0; l < 8; ++l) total += used[l];
  return total;
}

std::int64_t MarkViewRowsBaseline(const ViewMarking& p, int x0, int x1, int r0, int r1) {
  return MarkViewRowsBody(p, x0, x1, r0, r1);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
[[gnu::target("avx2")]] std::int64_t MarkViewRowsAvx2(const ViewMarking& p, int x0, int x1, int r0,
                                                      int r1) {
  return MarkViewRowsBody(p, x0, x1, r0, r1);
}
#endif

std::int64_t MarkViewRows(const ViewMarking& p, int x0, int x1, int r0, int r1) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (CpuHasAvx2()) return MarkViewRowsAvx2(p, x0, x1, r0, r1);
#endif
  return MarkViewRowsBaseline(p, x0, x1, r0, r1);
}

void RayTables(const OccupancyView& view, PointVolumeScratch& scratch) {
  const PinholeF k = PinholeF::From(view.intrinsics);
  scratch.ray_x.resize(static_cast<std::size_t>(view.depth->width()));
  scratch.ray_y.resize(static_cast<std::size_t>(view.depth->height()));
  for (std::size_t x = 0; x < scratch.ray_x.size(); ++x)
    scratch.ray_x[x] = (static_cast<float>(x) - k.cx) / k.fx;
  for (std::size_t y = 0; y < scratch.ray_y.size(); ++y)
    scratch.ray_y[y] = (static_cast<float>(y) - k.cy) / k.fy;
}

Status CheckViews(std::span<const OccupancyView> views) {
  for (std::size_t v = 0; v < views.size(); ++v) {
    const OccupancyView& view = views[v];
    if (view.depth == nullptr || view.depth->raw.empty()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("occupancy volume: view {} has no depth image", v));
    }
    if (view.mask != nullptr && (view.mask->width() != view.depth->width() ||
                                 view.mask->height() != view.depth->height())) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("occupancy volume: view {}: mask is {}x{}, depth {}x{}", v,
                                   view.mask->width(), view.mask->height(), view.depth->width(),
                                   view.depth->height()));
    }
  }
  return {};
}

// One blur pass inside `crop`, each pixel quantized as it is back-projected.
template <typename Volume>
Expected<std::vector<BlockIndex>> OccupancyFromViews(std::span<const OccupancyView> views,
                                                     const OccupancyConfig& config, Volume& volume,
                                                     PointVolumeScratch& scratch,
                                                     const Parallel& pool, const CropBox& crop) {
  const float voxel = volume.config().voxel_m;
  TELEMESH_ASSIGN_OR_RETURN(DenseBox box, BoxAround({}, voxel, config.smoothing_passes + 2, &crop));
  PrepareGrid(box, scratch);
  std::size_t used = 0;
  for (const OccupancyView& view : views) {
    const ViewMarking marking = PrepareViewMarking(view, box, crop, 1.0f / voxel, scratch);
    int x0, y0, x1, y1;
    ViewBox(view, x0, y0, x1, y1);
    used += static_cast<std::size_t>(pool.Reduce(
        y0, std::max(y0, y1), 16, std::int64_t{0},
        [&](std::int64_t r0, std::int64_t r1, std::int64_t n) {
          return n + MarkViewRows(marking, x0, x1, static_cast<int>(r0), static_cast<int>(r1));
        },
        [](std::int64_t a, std::int64_t b) { return a + b; }));
  }
  scratch.points_used = used;
  return FinishOnePass(box, config.iso, volume, scratch, pool);
}

}  // namespace

Expected<std::vector<BlockIndex>> BuildOccupancyVolume(std::span<const OccupancyView> views,
                                                       const OccupancyConfig& config,
                                                       TsdfVolume& volume,
                                                       PointVolumeScratch& scratch,
                                                       const Parallel& pool, const CropBox* crop) {
  TELEMESH_RETURN_IF_ERROR(CheckViews(views));
  if (config.smoothing_passes != 1 || crop == nullptr) {
    // The points' own box (or the dense blur) needs every point first.
    std::vector<Eigen::Vector3f>& points = scratch.points;
    points.clear();
    for (const OccupancyView& view : views) {
      RayTables(view, scratch);
      int x0, y0, x1, y1;
      ViewBox(view, x0, y0, x1, y1);
      ForEachViewPoint(view, scratch.ray_x.data(), scratch.ray_y.data(), x0, x1, y0, y1,
                       [&](float x, float y, float z) { points.emplace_back(x, y, z); });
    }
    return BuildOccupancyVolume(std::span<const Eigen::Vector3f>(points), config, volume, scratch,
                                pool, crop);
  }
  volume.Clear();
  return OccupancyFromViews(views, config, volume, scratch, pool, *crop);
}

Expected<std::vector<BlockIndex>> BuildOccupancyVolume(std::span<const OccupancyView> views,
                                                       const OccupancyConfig& config,
                                                       FrameTsdf& volume,
                                                       PointVolumeScratch& scratch,
                                                       const Parallel& pool, const CropBox& crop) {
  volume.Reset(0);
  scratch.points_used = 0;
  TELEMESH_RETURN_IF_ERROR(CheckViews(views));
  if (config.smoothing_passes != 1) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("occupancy volume: a FrameTsdf takes one blur pass, not {}",
                                 config.smoothing_passes));
  }
  return OccupancyFromViews(views, config, volume, scratch, pool, crop);
}

Expected<std::vector<BlockIndex>> BuildHoppeVolume(std::span<const Eigen::Vector3f> points,
                                                   std::span<const Eigen::Vector3f> normals,
                                                   const HoppeConfig& config, TsdfVolume& volume,
                                                   PointVolumeScratch& scratch) {
  volume.Clear();
  if (normals.size() != points.size()) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("hoppe volume: {} normals for {} points", normals.size(), points.size()));
  }
  if (points.empty()) return std::vector<BlockIndex>{};
  const float voxel = volume.config().voxel_m;
  const int band = std::max(1, config.band_voxels);
  TELEMESH_ASSIGN_OR_RETURN(DenseBox box, BoxAround(points, voxel, band + 1, nullptr));
  std::vector<float>& sd = scratch.field;
  std::vector<float>& d2 = scratch.weight_or_dist;
  const float kFar = std::numeric_limits<float>::infinity();
  sd.assign(box.size(), 0.0f);
  d2.assign(box.size(), kFar);
  const float inv = 1.0f / voxel;
  const float max_tangential2 = std::pow(config.max_tangential * voxel, 2.0f);
  for (std::size_t n = 0; n < points.size(); ++n) {
    const Eigen::Vector3f& p = points[n];
    const Eigen::Vector3f& nrm = normals[n];
    const int ci = static_cast<int>(std::floor(p.x() * inv + 0.5f));
    const int cj = static_cast<int>(std::floor(p.y() * inv + 0.5f));
    const int ck = static_cast<int>(std::floor(p.z() * inv + 0.5f));
    for (int k = ck - band; k <= ck + band; ++k) {
      for (int j = cj - band; j <= cj + band; ++j) {
        for (int i = ci - band; i <= ci + band; ++i) {
          const Eigen::Vector3f x(static_cast<float>(i) * voxel, static_cast<float>(j) * voxel,
                                  static_cast<float>(k) * voxel);
          const Eigen::Vector3f diff = x - p;
          const float dist2 = diff.squaredNorm();
          const std::size_t idx = box.Index(i - box.ox, j - box.oy, k - box.oz);
          if (dist2 >= d2[idx]) continue;
          const float along = nrm.dot(diff);
          if (dist2 - along * along > max_tangential2) continue;
          d2[idx] = dist2;
          sd[idx] = along;
        }
      }
    }
  }
  const float inv_trunc = 1.0f / volume.config().truncation_m;
  return CopyBlocks(
      box, volume, [&](std::size_t idx) { return d2[idx] < kFar; },
      [&](std::size_t idx) {
        return d2[idx] < kFar ? std::clamp(sd[idx] * inv_trunc, -1.0f, 1.0f) : 1.0f;
      },
      [&](std::size_t idx) { return d2[idx] < kFar ? 1.0f : 0.0f; });
}

}  // namespace telemesh::fusion
