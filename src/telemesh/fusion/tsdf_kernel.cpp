#include "telemesh/fusion/internal/tsdf_kernel.hpp"

#include <algorithm>
#include <bit>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "telemesh/fusion/band_blocks.hpp"

namespace telemesh::fusion::internal {
namespace {

#if TELEMESH_TSDF_AVX2
// Step 1's conversion of depth to metres with the mask's sign and the depth range (the SSE2 loop in
// PrepareDepth, the same operations) for pixels [0, 16 groups) of a row, sixteen at a time; bit i
// of kept[g] set when pixel 16 g + i keeps a positive depth.
__attribute__((target("avx2"))) void ConvertRowAvx2(const std::uint16_t* row, const std::uint8_t* m,
                                                    float* o, int groups, float to_m, float min_z,
                                                    float max_z, float rejected,
                                                    std::uint16_t* kept) {
  const __m256 scale = _mm256_set1_ps(to_m), lo_z = _mm256_set1_ps(min_z),
               hi_z = _mm256_set1_ps(max_z), reject = _mm256_set1_ps(rejected),
               zero = _mm256_setzero_ps();
  for (int g = 0; g < groups; ++g) {
    unsigned bits = 0;
    for (int h = 0; h < 2; ++h) {
      const int u = 16 * g + 8 * h;
      const __m256 d = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(_mm_loadu_si128(
                                         reinterpret_cast<const __m128i*>(row + u)))),
                                     scale);
      __m256 drop = zero;  // all ones where the mask rejects
      if (m != nullptr) {
        drop = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
            _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(m + u))),
            _mm256_setzero_si256()));
      }
      const __m256 valid =
          _mm256_and_ps(_mm256_cmp_ps(d, lo_z, _CMP_GE_OQ), _mm256_cmp_ps(d, hi_z, _CMP_LE_OQ));
      const __m256 signed_d =
          _mm256_or_ps(_mm256_andnot_ps(drop, d), _mm256_and_ps(drop, _mm256_mul_ps(d, reject)));
      const __m256 value = _mm256_and_ps(valid, signed_d);
      _mm256_storeu_ps(o + u, value);
      bits |= static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(value, zero, _CMP_GT_OQ)))
              << (8 * h);
    }
    kept[g] = static_cast<std::uint16_t>(bits);
  }
}
#endif

}  // namespace

Eigen::Vector3f BlockCorner(BlockIndex index, float voxel_m) {
  return {static_cast<float>(index.x * kBlockSide) * voxel_m,
          static_cast<float>(index.y * kBlockSide) * voxel_m,
          static_cast<float>(index.z * kBlockSide) * voxel_m};
}

void PrepareDepth(const DepthFrameInput& f, const TsdfConfig& config, const Parallel& pool,
                  [[maybe_unused]] bool avx2, std::vector<std::vector<std::uint64_t>>& chunk_keys,
                  std::vector<float>& out, std::vector<std::uint64_t>& keys_out) {
  const float min_z = config.min_depth_m, max_z = config.max_depth_m;
  const int stride = std::max(1, config.allocation_stride);
  const int chunks = std::max(1, pool.threads() * 4);
  chunk_keys.resize(static_cast<std::size_t>(chunks));
  const DepthImage& depth = *f.depth;
  const int width = depth.width(), height = depth.height();
  const MaskImage* mask = f.mask && !f.mask->empty() ? f.mask : nullptr;
  const float to_m = 1.0f / depth.units_per_m;
  const float rejected = f.carve_masked ? -1.0f : 0.0f;  // the sign of a masked-out pixel
  out.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
  const BandMarcher marcher(f, config);
  pool.For(0, chunks, 1, [&](std::int64_t cb, std::int64_t ce) {
    for (std::int64_t chunk = cb; chunk < ce; ++chunk) {
      std::vector<std::uint64_t>& keys = chunk_keys[static_cast<std::size_t>(chunk)];
      keys.clear();
      RecentKeys recent;
      const int v0 = static_cast<int>(chunk * height / chunks),
                v1 = static_cast<int>((chunk + 1) * height / chunks);
      for (int v = v0; v < v1; ++v) {
        const std::uint16_t* row = depth.raw.Row(v).data();
        const std::uint8_t* m = mask ? mask->Row(v).data() : nullptr;
        float* o = out.data() + static_cast<std::size_t>(v) * static_cast<std::size_t>(width);
        const bool march_row = v % stride == 0;
        const Eigen::Vector3f row_dir = marcher.RowDir(v);
        // Pixels to march, four at a time (eight with AVX2).
        std::array<int, 8> pending_u;
        std::array<float, 8> pending_z;
        int pending = 0;
        const auto flush = [&] {
#if TELEMESH_BAND_AVX2
          if (avx2) {
            marcher.March8(pending_u.data(), pending_z.data(), pending, row_dir, recent, keys);
            pending = 0;
            return;
          }
#endif
          marcher.March4(pending_u.data(), pending_z.data(), pending, row_dir, recent, keys);
          pending = 0;
        };
        const int group = avx2 ? 8 : 4;
        const auto march = [&](int u) {
          if (u % stride != 0) return;
          pending_u[static_cast<std::size_t>(pending)] = u;
          pending_z[static_cast<std::size_t>(pending)] = o[u];
          if (++pending == group) flush();
        };
        int u = 0;
#if TELEMESH_TSDF_AVX2
        if (avx2) {
          std::array<std::uint16_t, 64> kept;
          while (u + 16 <= width) {
            const int groups = std::min(64, (width - u) / 16);
            ConvertRowAvx2(row + u, m != nullptr ? m + u : nullptr, o + u, groups, to_m, min_z,
                           max_z, rejected, kept.data());
            for (int g = 0; march_row && g < groups; ++g) {
              for (unsigned k = kept[static_cast<std::size_t>(g)]; k != 0; k &= k - 1)
                march(u + 16 * g + std::countr_zero(k));
            }
            u += 16 * groups;
          }
        }
#endif
#if defined(__SSE2__)
        // Eight pixels at a time: depth to metres, the mask's sign, the depth range.
        const __m128 scale = _mm_set1_ps(to_m), lo_z = _mm_set1_ps(min_z),
                     hi_z = _mm_set1_ps(max_z), reject = _mm_set1_ps(rejected),
                     zero = _mm_setzero_ps();
        const __m128i zero_i = _mm_setzero_si128();
        for (; u + 8 <= width; u += 8) {
          const __m128i raw = _mm_loadu_si128(reinterpret_cast<const __m128i*>(row + u));
          __m128 d[2] = {_mm_mul_ps(_mm_cvtepi32_ps(_mm_unpacklo_epi16(raw, zero_i)), scale),
                         _mm_mul_ps(_mm_cvtepi32_ps(_mm_unpackhi_epi16(raw, zero_i)), scale)};
          __m128 drop[2] = {zero, zero};  // all ones where the mask rejects
          if (m != nullptr) {
            const __m128i m16 =
                _mm_unpacklo_epi8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(m + u)), zero_i);
            drop[0] = _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_unpacklo_epi16(m16, zero_i), zero_i));
            drop[1] = _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_unpackhi_epi16(m16, zero_i), zero_i));
          }
          int kept = 0;
          for (std::size_t h = 0; h < 2; ++h) {
            const __m128 valid = _mm_and_ps(_mm_cmpge_ps(d[h], lo_z), _mm_cmple_ps(d[h], hi_z));
            const __m128 signed_d = _mm_or_ps(_mm_andnot_ps(drop[h], d[h]),
                                              _mm_and_ps(drop[h], _mm_mul_ps(d[h], reject)));
            const __m128 value = _mm_and_ps(valid, signed_d);
            _mm_storeu_ps(o + u + 4 * static_cast<int>(h), value);
            kept |= _mm_movemask_ps(_mm_cmpgt_ps(value, zero)) << (4 * h);
          }
          if (!march_row) continue;
          for (; kept != 0; kept &= kept - 1)
            march(u + std::countr_zero(static_cast<unsigned>(kept)));
        }
#endif
        for (; u < width; ++u) {
          const float d = static_cast<float>(row[u]) * to_m;
          const float sign = m == nullptr || m[u] != 0 ? 1.0f : rejected;
          o[u] = d >= min_z && d <= max_z ? d * sign : 0.0f;
          if (march_row && o[u] > 0) march(u);
        }
        if (pending > 0) flush();
      }
    }
  });
  SortUnique(chunk_keys, keys_out);
}

BlockIndex IndexFromKey(std::uint64_t key) {
  const auto part = [&](int shift) {
    return static_cast<std::int32_t>(static_cast<std::int64_t>((key >> shift) & 0x1FFFFF) -
                                     kKeyOffset);
  };
  return {part(42), part(21), part(0)};
}

void SortUnique(const std::vector<std::vector<std::uint64_t>>& chunk_keys,
                std::vector<std::uint64_t>& keys) {
  keys.clear();
  for (const auto& k : chunk_keys) keys.insert(keys.end(), k.begin(), k.end());
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
}

}  // namespace telemesh::fusion::internal
