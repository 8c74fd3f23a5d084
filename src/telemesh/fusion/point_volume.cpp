#include "telemesh/fusion/point_volume.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>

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

Expected<DenseBox> BoxAround(std::span<const Eigen::Vector3f> points, float voxel_m, int margin) {
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = Eigen::Vector3f::Constant(std::numeric_limits<float>::lowest());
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
              TsdfVoxel& v =
                  block.voxels[static_cast<std::size_t>((z * kBlockSide + y) * kBlockSide + x)];
              v.tsdf = tsdf(row + static_cast<std::size_t>(x));
              v.weight = weight(row + static_cast<std::size_t>(x));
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

// One blur pass as a scatter (see BuildOccupancyVolume): the [1 2 1] / 4 kernel per axis.
constexpr float kBinomial[3] = {0.25f, 0.5f, 0.25f};

Expected<std::vector<BlockIndex>> OccupancyOnePass(std::span<const Eigen::Vector3f> points,
                                                   const DenseBox& box, float iso,
                                                   TsdfVolume& volume, PointVolumeScratch& scratch,
                                                   const Parallel& pool) {
  constexpr int kB = kBlockSide;
  constexpr auto kVoxels = static_cast<std::size_t>(kBlockVoxels);
  const int nbx = box.nx / kB, nby = box.ny / kB, nbz = box.nz / kB;
  std::vector<std::int32_t>& block_slot = scratch.block_slot;
  std::vector<float>& slots = scratch.slots;
  std::vector<std::uint8_t>& occupied = scratch.occupied;
  std::vector<std::int32_t>& slot_block = scratch.slot_block;
  block_slot.assign(
      static_cast<std::size_t>(nbx) * static_cast<std::size_t>(nby) * static_cast<std::size_t>(nbz),
      -1);
  slot_block.clear();
  // The slot of box block (bx, by, bz), taken on first use. Slots beyond the buffers' size are
  // appended as zeros; used ones are zeroed again below, so every slot starts at zero.
  const auto slot_of = [&](int bx, int by, int bz) -> std::size_t {
    const auto b = static_cast<std::size_t>((bz * nby + by) * nbx + bx);
    std::int32_t& s = block_slot[b];
    if (s < 0) {
      s = static_cast<std::int32_t>(slot_block.size());
      slot_block.push_back(static_cast<std::int32_t>(b));
      const std::size_t need = slot_block.size() * kVoxels;
      if (slots.size() < need) {
        slots.resize(need, 0.0f);
        occupied.resize(need, 0);
      }
    }
    return static_cast<std::size_t>(s) * kVoxels;
  };
  const auto local = [](int x, int y, int z) {
    return static_cast<std::size_t>((z * kB + y) * kB + x);
  };
  const float inv = 1.0f / volume.config().voxel_m;
  // Pass 1: mark the occupied voxels (0/1: a voxel counts once however many points it holds).
  // Branch-free per point but for a block's first point, which the row order makes rare.
  // Each point's block of the box and voxel in it, (block << 9) | voxel (the box has at most
  // 2^27 voxels), quantized in parallel: the bulk of the per-point work.
  std::vector<std::uint32_t>& code = scratch.voxel_code;
  code.resize(points.size());
  pool.For(0, static_cast<std::int64_t>(points.size()), 8192,
           [&](std::int64_t n0, std::int64_t n1) {
             const int ox = box.ox, oy = box.oy, oz = box.oz;
             for (auto n = static_cast<std::size_t>(n0); n < static_cast<std::size_t>(n1); ++n) {
               // Box voxel (i, j, k) >= 0; the box's margin keeps its 27 neighbours inside the box.
               const Eigen::Vector3f& p = points[n];
               const int i = FloorToInt(p.x() * inv + 0.5f) - ox;
               const int j = FloorToInt(p.y() * inv + 0.5f) - oy;
               const int k = FloorToInt(p.z() * inv + 0.5f) - oz;
               const int b = ((k >> 3) * nby + (j >> 3)) * nbx + (i >> 3);  // kB = 8
               code[n] = (static_cast<std::uint32_t>(b) << 9) |
                         static_cast<std::uint32_t>(local(i & 7, j & 7, k & 7));
             }
           });
  // Locals only in this loop: a byte store may alias anything, so values reached through
  // references would be reloaded after every store.
  std::uint8_t* occ = occupied.data();
  const std::int32_t* slot_of_block = block_slot.data();
  const std::uint32_t* codes = code.data();
  const std::size_t num_points = points.size();
  for (std::size_t n = 0; n < num_points; ++n) {
    const std::uint32_t c = codes[n];
    std::int32_t slot = slot_of_block[c >> 9];
    if (slot < 0) {
      const auto b = static_cast<int>(c >> 9);
      slot =
          static_cast<std::int32_t>(slot_of(b % nbx, (b / nbx) % nby, b / (nbx * nby)) / kVoxels);
      occ = occupied.data();  // the buffers may have grown
    }
    occ[static_cast<std::size_t>(slot) * kVoxels + (c & 511u)] = 1;
  }
  // Pass 2: each occupied voxel adds the kernel to its 27 neighbours, block by block. Slots the
  // scatter opens have no occupied voxel, so only the first `marked` slots are read.
  const std::size_t marked = slot_block.size();
  for (std::size_t slot = 0; slot < marked; ++slot) {
    const int b = slot_block[slot];
    const int bx = b % nbx, by = (b / nbx) % nby, bz = b / (nbx * nby);
    const std::size_t base = slot * kVoxels;
    for (int v = 0; v < kB * kB * kB; ++v) {
      if ((v & 7) == 0) {
        std::uint64_t row8;  // a voxel row of 8 flags at once: most rows are empty
        std::memcpy(&row8, occupied.data() + base + static_cast<std::size_t>(v), sizeof(row8));
        if (row8 == 0) {
          v += 7;
          continue;
        }
      }
      if (occupied[base + static_cast<std::size_t>(v)] == 0) continue;
      const int x = v & 7, y = (v >> 3) & 7, z = v >> 6;
      if (x >= 1 && x < kB - 1 && y >= 1 && y < kB - 1 && z >= 1 && z < kB - 1) {
        float* f = slots.data() + base;  // all 27 neighbours in this block
        for (int dz = -1; dz <= 1; ++dz) {
          for (int dy = -1; dy <= 1; ++dy) {
            const float wyz = kBinomial[dy + 1] * kBinomial[dz + 1];
            float* row = f + local(x, y + dy, z + dz);
            row[-1] += 0.25f * wyz;
            row[0] += 0.5f * wyz;
            row[1] += 0.25f * wyz;
          }
        }
        continue;
      }
      // On a block's face: the neighbours span up to 2 x 2 x 2 blocks. Per axis and offset d,
      // the neighbour's block step (-1, 0, 1) and its coordinate in that block.
      int step[3][3], at[3][3];
      const int c[3] = {x, y, z};
      for (int a = 0; a < 3; ++a) {
        for (int d = -1; d <= 1; ++d) {
          const int w = c[a] + d;
          step[a][d + 1] = w < 0 ? -1 : (w >= kB ? 1 : 0);
          at[a][d + 1] = w & 7;
        }
      }
      std::size_t near[3][3][3];  // slot base by block step + 1 (only the steps that occur)
      for (int sz = z == 0 ? -1 : 0; sz <= (z == kB - 1 ? 1 : 0); ++sz) {
        for (int sy = y == 0 ? -1 : 0; sy <= (y == kB - 1 ? 1 : 0); ++sy) {
          for (int sx = x == 0 ? -1 : 0; sx <= (x == kB - 1 ? 1 : 0); ++sx) {
            near[sz + 1][sy + 1][sx + 1] = slot_of(bx + sx, by + sy, bz + sz);
          }
        }
      }
      for (int dz = 0; dz < 3; ++dz) {
        for (int dy = 0; dy < 3; ++dy) {
          const float wyz = kBinomial[dy] * kBinomial[dz];
          for (int dx = 0; dx < 3; ++dx) {
            const std::size_t t = near[step[2][dz] + 1][step[1][dy] + 1][step[0][dx] + 1];
            slots[t + local(at[0][dx], at[1][dy], at[2][dz])] += kBinomial[dx] * wyz;
          }
        }
      }
    }
  }
  std::vector<BlockIndex> written;
  written.reserve(slot_block.size());
  for (std::size_t s = 0; s < slot_block.size(); ++s) {
    const int b = slot_block[s];
    const BlockIndex index{box.ox / kB + b % nbx, box.oy / kB + (b / nbx) % nby,
                           box.oz / kB + b / (nbx * nby)};
    TsdfBlock& block = volume.Allocate(index);
    float* f = slots.data() + s * kVoxels;
    for (std::size_t v = 0; v < kVoxels; ++v) {
      block.voxels[v].tsdf = std::clamp(iso - f[v], -1.0f, 1.0f);
      block.voxels[v].weight = 1.0f;
    }
    std::fill(f, f + kVoxels, 0.0f);
    std::fill_n(occupied.data() + s * kVoxels, kVoxels, std::uint8_t{0});
    written.push_back(index);
  }
  std::sort(written.begin(), written.end());
  return written;
}

}  // namespace

Expected<std::vector<BlockIndex>> BuildOccupancyVolume(std::span<const Eigen::Vector3f> points,
                                                       const OccupancyConfig& config,
                                                       TsdfVolume& volume,
                                                       PointVolumeScratch& scratch,
                                                       const Parallel& pool) {
  volume.Clear();
  if (points.empty()) return std::vector<BlockIndex>{};
  const float voxel = volume.config().voxel_m;
  TELEMESH_ASSIGN_OR_RETURN(DenseBox box, BoxAround(points, voxel, config.smoothing_passes + 2));
  if (config.smoothing_passes == 1)
    return OccupancyOnePass(points, box, config.iso, volume, scratch, pool);
  std::vector<float>& f = scratch.field;
  std::vector<float>& tmp = scratch.weight_or_dist;
  f.assign(box.size(), 0.0f);
  const float inv = 1.0f / voxel;
  for (const Eigen::Vector3f& p : points) {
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
  TELEMESH_ASSIGN_OR_RETURN(DenseBox box, BoxAround(points, voxel, band + 1));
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
