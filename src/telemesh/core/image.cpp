#include "telemesh/core/image.hpp"

#include <cmath>

namespace telemesh {

Eigen::Vector3f SampleBilinear(const ColorImage& img, float u, float v) {
  const int x0 = std::clamp(static_cast<int>(std::floor(u)), 0, img.width() - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(v)), 0, img.height() - 1);
  const int x1 = std::min(x0 + 1, img.width() - 1), y1 = std::min(y0 + 1, img.height() - 1);
  const float ax = std::clamp(u - static_cast<float>(x0), 0.0f, 1.0f);
  const float ay = std::clamp(v - static_cast<float>(y0), 0.0f, 1.0f);
  const auto c = [&](int x, int y) {
    const Rgb8 p = img(x, y);
    return Eigen::Vector3f(p.r, p.g, p.b);
  };
  return (1 - ay) * ((1 - ax) * c(x0, y0) + ax * c(x1, y0)) +
         ay * ((1 - ax) * c(x0, y1) + ax * c(x1, y1));
}

void DepthImage::ToMetres(DepthImageM& out) const {
  out.Resize(raw.width(), raw.height());
  const float inv = 1.0f / units_per_m;
  const std::uint16_t* src = raw.data();
  float* dst = out.data();
  const std::size_t n = raw.size();
  for (std::size_t i = 0; i < n; ++i) dst[i] = static_cast<float>(src[i]) * inv;
}

}  // namespace telemesh
