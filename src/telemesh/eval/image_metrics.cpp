#include "telemesh/eval/image_metrics.hpp"

#include <cmath>
#include <limits>

#include <fmt/format.h>

namespace telemesh::eval {

Expected<double> Psnr(ImageView<const Rgb8> a, ImageView<const Rgb8> b,
                      ImageView<const std::uint8_t> mask) {
  if (a.width() != b.width() || a.height() != b.height()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("images are {} x {} and {} x {}", a.width(), a.height(), b.width(),
                                 b.height()));
  }
  if (!mask.empty() && (mask.width() != a.width() || mask.height() != a.height())) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("mask is {} x {}, images are {} x {}", mask.width(), mask.height(),
                                 a.width(), a.height()));
  }
  double se = 0;
  std::size_t n = 0;
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      if (!mask.empty() && mask(x, y) == 0) continue;
      const Rgb8 p = a(x, y), q = b(x, y);
      const double dr = p.r - q.r, dg = p.g - q.g, db = p.b - q.b;
      se += dr * dr + dg * dg + db * db;
      n += 3;
    }
  }
  if (n == 0) return MakeError(ErrorCode::kInvalidArgument, "no pixels selected by the mask");
  if (se == 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(255.0 * 255.0 / (se / static_cast<double>(n)));
}

void BoxDownsample(ImageView<const Rgb8> in, int factor, ColorImage& out) {
  const int w = in.width() / factor, h = in.height() / factor;
  out.Resize(w, h);
  const int area = factor * factor;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      int r = 0, g = 0, b = 0;
      for (int j = 0; j < factor; ++j)
        for (int i = 0; i < factor; ++i) {
          const Rgb8 p = in(x * factor + i, y * factor + j);
          r += p.r;
          g += p.g;
          b += p.b;
        }
      out(x, y) = {static_cast<std::uint8_t>((r + area / 2) / area),
                   static_cast<std::uint8_t>((g + area / 2) / area),
                   static_cast<std::uint8_t>((b + area / 2) / area)};
    }
}

void BoxDownsampleMask(ImageView<const std::uint8_t> mask, int factor, MaskImage& mask_out) {
  const int w = mask.width() / factor, h = mask.height() / factor;
  mask_out.Resize(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      bool all = true;
      for (int j = 0; j < factor && all; ++j)
        for (int i = 0; i < factor && all; ++i) all = mask(x * factor + i, y * factor + j) != 0;
      mask_out(x, y) = all ? 255 : 0;
    }
}

}  // namespace telemesh::eval
