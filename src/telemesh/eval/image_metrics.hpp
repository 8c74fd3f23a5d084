// Image similarity for rendered views.
#pragma once

#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::eval {

// Peak signal-to-noise ratio in dB over the RGB channels of the pixels where `mask` is non-zero
// (every pixel when the mask is empty). Identical images give +infinity. Errors: different sizes,
// or an empty selection.
Expected<double> Psnr(ImageView<const Rgb8> a, ImageView<const Rgb8> b,
                      ImageView<const std::uint8_t> mask = {});

}  // namespace telemesh::eval
