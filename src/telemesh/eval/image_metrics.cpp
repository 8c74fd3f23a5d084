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

}  // namespace telemesh::eval
