#include "telemesh/preprocess/depth_filter.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "telemesh/core/cpu_features.hpp"

namespace telemesh::preprocess {
namespace {

constexpr int kMaxRadius = 8;

// exp(-t) for t in [0, kExpRange), sampled kExpSteps per unit; beyond it the weight is 0.
constexpr int kExpSteps = 32;
constexpr int kExpRange = 9;
struct ExpTable {
  std::array<float, kExpSteps * kExpRange> w;
  ExpTable() {
    for (std::size_t i = 0; i < w.size(); ++i) {
      w[i] = std::exp(-(static_cast<float>(i) + 0.5f) / kExpSteps);
    }
  }
  float operator()(float t) const {
    const auto i = static_cast<std::size_t>(t * kExpSteps);
    return i < w.size() ? w[i] : 0.0f;
  }
};
const ExpTable& Exp() {
  static const ExpTable table;
  return table;
}

// Spatial Gaussian weights of a (2 r + 1)^2 window, row-major.
std::array<float, (2 * kMaxRadius + 1) * (2 * kMaxRadius + 1)> SpatialWeights(int r, float sigma) {
  std::array<float, (2 * kMaxRadius + 1) * (2 * kMaxRadius + 1)> w{};
  const int side = 2 * r + 1;
  for (int dy = -r; dy <= r; ++dy) {
    for (int dx = -r; dx <= r; ++dx) {
      w[static_cast<std::size_t>((dy + r) * side + dx + r)] =
          std::exp(-static_cast<float>(dx * dx + dy * dy) / (2 * sigma * sigma));
    }
  }
  return w;
}

// The shared body of the bilateral and joint bilateral filters; Guide is a no-op for the plain one.
template <bool kJoint>
void Bilateral(DepthImage& depth, const ColorImage* guide, const BilateralConfig& config,
               Image<std::uint16_t>& scratch, const Parallel& pool) {
  const int w = depth.width(), h = depth.height();
  const int r = std::clamp(config.radius, 1, kMaxRadius);
  const int side = 2 * r + 1;
  const auto spatial = SpatialWeights(r, config.sigma_px);
  const ExpTable& ex = Exp();
  scratch = depth.raw;
  const float to_m = 1.0f / depth.units_per_m;
  const float inv_color = 1.0f / (2 * config.sigma_color * config.sigma_color);
  pool.For(0, h, 8, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < w; ++x) {
        const std::uint16_t c = scratch(x, y);
        if (c == 0) continue;
        const float z = static_cast<float>(c) * to_m;
        const float sigma_raw = std::max(config.sigma_depth_m * z * z * depth.units_per_m, 0.5f);
        const float inv_range = 1.0f / (2 * sigma_raw * sigma_raw);
        Rgb8 cc{};
        if constexpr (kJoint) cc = (*guide)(x, y);
        float sum = 0, wsum = 0;
        for (int dy = -r; dy <= r; ++dy) {
          const int yy = y + dy;
          if (yy < 0 || yy >= h) continue;
          for (int dx = -r; dx <= r; ++dx) {
            const int xx = x + dx;
            if (xx < 0 || xx >= w) continue;
            const std::uint16_t n = scratch(xx, yy);
            if (n == 0) continue;
            const float diff = static_cast<float>(n) - static_cast<float>(c);
            float t = diff * diff * inv_range;
            if constexpr (kJoint) {
              const Rgb8 nc = (*guide)(xx, yy);
              const float dr = static_cast<float>(nc.r) - static_cast<float>(cc.r);
              const float dg = static_cast<float>(nc.g) - static_cast<float>(cc.g);
              const float db = static_cast<float>(nc.b) - static_cast<float>(cc.b);
              t += (dr * dr + dg * dg + db * db) * inv_color;
            }
            const float wt = spatial[static_cast<std::size_t>((dy + r) * side + dx + r)] * ex(t);
            sum += wt * static_cast<float>(n);
            wsum += wt;
          }
        }
        // wsum > 0: the centre pixel always votes with weight spatial(0) * exp(0).
        depth.raw(x, y) = static_cast<std::uint16_t>(std::lround(sum / wsum));
      }
    }
  });
}

}  // namespace

std::int64_t GateDepth(DepthImage& depth, float min_m, float max_m) {
  const auto lo = static_cast<std::uint32_t>(std::max(0.0f, min_m * depth.units_per_m));
  const std::uint32_t hi =
      max_m > 0 ? static_cast<std::uint32_t>(max_m * depth.units_per_m) : std::uint32_t{0xFFFF};
  std::int64_t removed = 0;
  for (std::uint16_t& d : depth.raw.pixels()) {
    if (d != 0 && (d < lo || d > hi)) {
      d = 0;
      ++removed;
    }
  }
  return removed;
}

std::int64_t FillHoles(DepthImage& depth, const HoleFillConfig& config,
                       Image<std::uint16_t>& scratch, const Parallel& pool) {
  const int w = depth.width(), h = depth.height();
  const int r = std::clamp(config.radius, 1, kMaxRadius);
  const int side = 2 * r + 1;
  const auto spatial = SpatialWeights(r, config.sigma_px);
  const float spread = config.max_spread_m * depth.units_per_m;
  scratch = depth.raw;
  return pool.Reduce(
      0, h, 8, std::int64_t{0},
      [&](std::int64_t y0, std::int64_t y1, std::int64_t filled) {
        for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
          for (int x = 0; x < w; ++x) {
            if (scratch(x, y) != 0) continue;
            int valid = 0;
            std::uint16_t nearest = 0xFFFF;
            for (int dy = -r; dy <= r; ++dy) {
              for (int dx = -r; dx <= r; ++dx) {
                if (!scratch.Contains(x + dx, y + dy)) continue;
                const std::uint16_t n = scratch(x + dx, y + dy);
                if (n == 0) continue;
                ++valid;
                nearest = std::min(nearest, n);
              }
            }
            if (valid < config.min_valid) continue;
            float sum = 0, wsum = 0;
            for (int dy = -r; dy <= r; ++dy) {
              for (int dx = -r; dx <= r; ++dx) {
                if (!scratch.Contains(x + dx, y + dy)) continue;
                const std::uint16_t n = scratch(x + dx, y + dy);
                if (n == 0 || (spread > 0 && static_cast<float>(n - nearest) > spread)) continue;
                const float wt = spatial[static_cast<std::size_t>((dy + r) * side + dx + r)];
                sum += wt * static_cast<float>(n);
                wsum += wt;
              }
            }
            depth.raw(x, y) = static_cast<std::uint16_t>(std::lround(sum / wsum));
            ++filled;
          }
        }
        return filled;
      },
      [](std::int64_t a, std::int64_t b) { return a + b; });
}

void BilateralFilter(DepthImage& depth, const BilateralConfig& config,
                     Image<std::uint16_t>& scratch, const Parallel& pool) {
  Bilateral<false>(depth, nullptr, config, scratch, pool);
}

Status JointBilateralFilter(DepthImage& depth, const ColorImage& guide,
                            const BilateralConfig& config, Image<std::uint16_t>& scratch,
                            const Parallel& pool) {
  if (guide.width() != depth.width() || guide.height() != depth.height()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("joint bilateral filter: the guide image is {}x{} but the depth "
                                 "image is {}x{}; register the colour to depth first",
                                 guide.width(), guide.height(), depth.width(), depth.height()));
  }
  Bilateral<true>(depth, &guide, config, scratch, pool);
  return {};
}

void TemporalMedian::Apply(DepthImage& depth) {
  Image<std::uint16_t>& cur = depth.raw;
  if (frames_seen_ > 0 &&
      (history_[0].width() != cur.width() || history_[0].height() != cur.height())) {
    frames_seen_ = 0;
  }
  if (frames_seen_ < 2) {
    history_[static_cast<std::size_t>(frames_seen_)] = cur;
    ++frames_seen_;
    oldest_ = 0;
    return;
  }
  Image<std::uint16_t>& a = history_[static_cast<std::size_t>(oldest_)];
  const Image<std::uint16_t>& b = history_[static_cast<std::size_t>(1 - oldest_)];
  std::uint16_t* c = cur.data();
  std::uint16_t* pa = a.data();
  const std::uint16_t* pb = b.data();
  for (std::size_t i = 0; i < cur.size(); ++i) {
    const std::uint16_t newest = c[i], older = pa[i], middle = pb[i];
    pa[i] = newest;  // the oldest slot takes the raw newest frame
    const int valid = (newest != 0) + (older != 0) + (middle != 0);
    if (valid == 3) {
      c[i] = std::max(std::min(newest, older), std::min(std::max(newest, older), middle));
    } else if (valid == 2 && newest == 0) {
      c[i] = static_cast<std::uint16_t>((older + middle + 1) / 2);  // a one-frame dropout
    }
  }
  oldest_ = 1 - oldest_;
}

namespace {

// The flying-pixel test's limits in raw units.
struct FlyLimits {
  std::int32_t min_jump = 0;
  float rel = 0;
  // The interior's 16-bit form: rel in 1/65536 steps, so its limit may be one unit below the
  // float one (0.03 of 2000 mm: 59 instead of 60).
  std::uint16_t min_jump16 = 0;
  std::uint32_t rel_q16 = 0;
};

FlyLimits MakeFlyLimits(const FlyingPixelConfig& config, float units_per_m) {
  FlyLimits l;
  // |n - d| is an integer, so |n - d| > max(min_jump, rel * d) exactly when it exceeds the
  // floor of that limit: the test runs in integers.
  l.min_jump =
      static_cast<std::int32_t>(std::floor(std::max(0.0f, config.min_jump_m * units_per_m)));
  l.rel = std::max(0.0f, config.relative_jump);
  l.min_jump16 = static_cast<std::uint16_t>(std::min(l.min_jump, std::int32_t{65535}));
  l.rel_q16 = static_cast<std::uint32_t>(std::lround(std::min(l.rel, 0.99998f) * 65536.0f));
  return l;
}

// The flying-pixel test of every pixel of `box` in a w x h image, reading `src`: the image's
// pixels over the box grown by one (clipped to the image), src(0, 0) being image pixel (ox, oy).
// Writes each pixel of the box (0 if it flies, else its depth) to `out` and returns how many flew.
// The interior of a row, [i0, i1) with both neighbours on every side: branch-free 16-bit
// arithmetic that the compiler vectorizes (8 pixels wide in the baseline build, 16 in the AVX2
// copy FlyRowInterior picks on CPUs that have it).
[[gnu::always_inline]] inline std::int64_t FlyRowInteriorBody(const std::uint16_t* up,
                                                              const std::uint16_t* row,
                                                              const std::uint16_t* down,
                                                              std::uint16_t* dst, int i0, int i1,
                                                              const FlyLimits& lim) {
  const std::uint32_t rel_q16 = lim.rel_q16;
  const std::uint16_t min_jump = lim.min_jump16;
  std::int64_t removed = 0;
  for (int i = i0; i < i1; ++i) {
    const std::uint16_t d = row[i];
    const auto scaled = static_cast<std::uint16_t>((std::uint32_t{d} * rel_q16) >> 16);
    const std::uint16_t l = std::max(min_jump, scaled);
    const auto far16 = [d, l](std::uint16_t n) -> bool {
      const auto diff = static_cast<std::uint16_t>(n > d ? n - d : d - n);
      return (n != 0) & (diff > l);
    };
    const bool fly =
        (d != 0) &
        ((far16(row[i - 1]) & far16(row[i + 1])) | (far16(up[i]) & far16(down[i])) |
         (far16(up[i - 1]) & far16(down[i + 1])) | (far16(up[i + 1]) & far16(down[i - 1])));
    dst[i] = fly ? std::uint16_t{0} : d;
    removed += fly;
  }
  return removed;
}

std::int64_t FlyRowInteriorBaseline(const std::uint16_t* up, const std::uint16_t* row,
                                    const std::uint16_t* down, std::uint16_t* dst, int i0, int i1,
                                    const FlyLimits& lim) {
  return FlyRowInteriorBody(up, row, down, dst, i0, i1, lim);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
[[gnu::target("avx2")]] std::int64_t FlyRowInteriorAvx2(const std::uint16_t* up,
                                                        const std::uint16_t* row,
                                                        const std::uint16_t* down,
                                                        std::uint16_t* dst, int i0, int i1,
                                                        const FlyLimits& lim) {
  return FlyRowInteriorBody(up, row, down, dst, i0, i1, lim);
}
#endif

std::int64_t FlyRowInterior(const std::uint16_t* up, const std::uint16_t* row,
                            const std::uint16_t* down, std::uint16_t* dst, int i0, int i1,
                            const FlyLimits& lim) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (CpuHasAvx2()) return FlyRowInteriorAvx2(up, row, down, dst, i0, i1, lim);
#endif
  return FlyRowInteriorBaseline(up, row, down, dst, i0, i1, lim);
}

std::int64_t FlyBox(const Image<std::uint16_t>& src, int ox, int oy, int w, int h,
                    const PixelBox& box, const FlyLimits& lim, Image<std::uint16_t>& out,
                    const Parallel& pool) {
  return pool.Reduce(
      box.y0, box.y1, 16, std::int64_t{0},
      [&](std::int64_t y0, std::int64_t y1, std::int64_t removed) {
        for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
          // Rows above and below; at the image border the missing row reads as holes (0), and a
          // missing neighbour does not make an edge: holes are common inside surfaces. Index i of
          // a row is image column ox + i.
          const std::uint16_t* up = y > 0 ? src.Row(y - 1 - oy).data() : nullptr;
          const std::uint16_t* row = src.Row(y - oy).data();
          const std::uint16_t* down = y + 1 < h ? src.Row(y + 1 - oy).data() : nullptr;
          std::uint16_t* dst = out.Row(y).data() + ox;
          const auto limit_of = [&](std::int32_t d) {
            return std::max(lim.min_jump,
                            static_cast<std::int32_t>(static_cast<float>(d) * lim.rel));
          };
          const auto far = [](std::int32_t n, std::int32_t d, std::int32_t limit) -> bool {
            return (n != 0) & (std::abs(n - d) > limit);
          };
          // Border pixels (first and last column, first and last row): bounds-checked.
          const auto at = [&](const std::uint16_t* r, int i) -> std::int32_t {
            return r == nullptr || ox + i < 0 || ox + i >= w ? 0 : r[i];
          };
          const auto checked = [&](int i) {
            const std::int32_t d = row[i];
            const std::int32_t l = limit_of(d);
            const bool fly = d != 0 && ((far(at(row, i - 1), d, l) & far(at(row, i + 1), d, l)) |
                                        (far(at(up, i), d, l) & far(at(down, i), d, l)) |
                                        (far(at(up, i - 1), d, l) & far(at(down, i + 1), d, l)) |
                                        (far(at(up, i + 1), d, l) & far(at(down, i - 1), d, l)));
            dst[i] = fly ? std::uint16_t{0} : row[i];
            removed += fly;
          };
          int i0 = box.x0 - ox, i1 = box.x1 - ox;
          if (up == nullptr || down == nullptr || w < 3) {
            for (int i = i0; i < i1; ++i) checked(i);
            continue;
          }
          if (box.x0 == 0) checked(i0++);
          if (box.x1 == w && i1 > i0) checked(--i1);
          removed += FlyRowInterior(up, row, down, dst, i0, i1, lim);
        }
        return removed;
      },
      [](std::int64_t a, std::int64_t b) { return a + b; });
}

PixelBox Clip(const PixelBox& b, int w, int h) {
  PixelBox c{std::max(b.x0, 0), std::max(b.y0, 0), std::min(b.x1, w), std::min(b.y1, h)};
  if (c.empty()) c = {};
  return c;
}

}  // namespace

std::int64_t RemoveFlyingPixels(DepthImage& depth, const FlyingPixelConfig& config,
                                Image<std::uint16_t>& scratch, const Parallel& pool) {
  const int w = depth.width(), h = depth.height();
  scratch = depth.raw;  // the test reads the unfiltered image, so removal does not cascade
  return FlyBox(scratch, 0, 0, w, h, {0, 0, w, h}, MakeFlyLimits(config, depth.units_per_m),
                depth.raw, pool);
}

RawRange GateRange(float units_per_m, float min_m, float max_m) {
  // As GateDepth: keep lo <= d <= hi (d != 0).
  const float lo = std::max(1.0f, std::floor(std::max(0.0f, min_m * units_per_m)));
  const float hi = max_m > 0 ? std::floor(max_m * units_per_m) : 65535.0f;
  if (lo > 65535.0f || hi < lo) return {0xFFFF, 0};  // keeps nothing
  return {static_cast<std::uint16_t>(lo), static_cast<std::uint16_t>(std::min(hi, 65535.0f))};
}

namespace {

// The box of the pixels where keep(pixel) holds. any(r, n) tells whether it holds for one of n
// pixels with a branch-free OR (vectorized); only the columns outside the box so far are searched,
// and only when `any` finds a hit there.
template <typename T, typename Any, typename Keep>
PixelBox BoxOf(const Image<T>& image, Any any, Keep keep) {
  const int w = image.width(), h = image.height();
  PixelBox b{w, h, 0, 0};
  for (int y = 0; y < h; ++y) {
    const T* r = image.Row(y).data();
    if (!any(r, w)) continue;
    b.y0 = std::min(b.y0, y);
    b.y1 = y + 1;
    if (b.x0 > 0 && any(r, b.x0)) {
      for (int x = 0; x < b.x0; ++x) {
        if (keep(r[x])) {
          b.x0 = x;
          break;
        }
      }
    }
    if (b.x1 < w && any(r + b.x1, w - b.x1)) {
      for (int x = w - 1; x >= b.x1; --x) {
        if (keep(r[x])) {
          b.x1 = x + 1;
          break;
        }
      }
    }
  }
  return b.empty() ? PixelBox{} : b;
}

}  // namespace

PixelBox NonZeroBox(const MaskImage& mask) {
  return BoxOf(
      mask,
      [](const std::uint8_t* r, int w) {
        std::uint8_t any = 0;
        for (int x = 0; x < w; ++x) any |= r[x];
        return any != 0;
      },
      [](std::uint8_t m) { return m != 0; });
}

PixelBox DepthRangeBox(const DepthImage& depth, RawRange range) {
  const std::uint16_t lo = std::max<std::uint16_t>(range.lo, 1), hi = range.hi;
  // d - lo <= hi - lo in unsigned 16-bit arithmetic is lo <= d <= hi in one compare.
  const auto span = static_cast<std::uint16_t>(hi - lo);
  const auto keep = [lo, span](std::uint16_t d) {
    return static_cast<std::uint16_t>(d - lo) <= span;
  };
  if (hi < lo) return {};
  return BoxOf(
      depth.raw,
      [keep](const std::uint16_t* r, int w) {
        std::uint16_t any = 0;
        for (int x = 0; x < w; ++x) any |= static_cast<std::uint16_t>(keep(r[x]));
        return any != 0;
      },
      keep);
}

std::int64_t GateAndRemoveFlyingPixels(const DepthImage& in, float min_m, float max_m,
                                       const FlyingPixelConfig* flying, PixelBox box,
                                       DepthImage& out, Image<std::uint16_t>& scratch,
                                       const Parallel& pool) {
  const int w = in.width(), h = in.height();
  const float units = in.units_per_m;
  box = Clip(box, w, h);
  // The gated pixels the test reads: the box grown by one, clipped (only the box without the test).
  const int grow = flying != nullptr ? 1 : 0;
  const PixelBox g = box.empty()
                         ? PixelBox{}
                         : Clip({box.x0 - grow, box.y0 - grow, box.x1 + grow, box.y1 + grow}, w, h);
  const RawRange keep = GateRange(units, min_m, max_m);
  scratch.Resize(g.x1 - g.x0, g.y1 - g.y0);
  pool.For(g.y0, g.y1, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      const std::uint16_t* src = in.raw.Row(y).data() + g.x0;
      std::uint16_t* dst = scratch.Row(y - g.y0).data();
      for (int i = 0; i < g.x1 - g.x0; ++i) {
        const std::uint16_t d = src[i];
        dst[i] = ((d >= keep.lo) & (d <= keep.hi)) ? d : std::uint16_t{0};
      }
    }
  });
  // `in` is read for the last time above, so `out` may be `in`.
  if (&out != &in) out.raw.Resize(w, h);
  out.units_per_m = units;
  pool.For(0, h, 32, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      std::uint16_t* r = out.raw.Row(y).data();
      if (y < box.y0 || y >= box.y1) {
        std::fill(r, r + w, std::uint16_t{0});
        continue;
      }
      std::fill(r, r + box.x0, std::uint16_t{0});
      std::fill(r + box.x1, r + w, std::uint16_t{0});
      if (flying == nullptr) {
        std::copy_n(scratch.Row(y - g.y0).data() + (box.x0 - g.x0), box.x1 - box.x0, r + box.x0);
      }
    }
  });
  if (flying == nullptr || box.empty()) return 0;
  return FlyBox(scratch, g.x0, g.y0, w, h, box, MakeFlyLimits(*flying, units), out.raw, pool);
}

}  // namespace telemesh::preprocess
