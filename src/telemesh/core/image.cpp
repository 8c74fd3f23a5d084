#include "telemesh/core/image.hpp"

namespace telemesh {

void DepthImage::ToMetres(DepthImageM& out) const {
  out.Resize(raw.width(), raw.height());
  const float inv = 1.0f / units_per_m;
  const std::uint16_t* src = raw.data();
  float* dst = out.data();
  const std::size_t n = raw.size();
  for (std::size_t i = 0; i < n; ++i) dst[i] = static_cast<float>(src[i]) * inv;
}

}  // namespace telemesh
