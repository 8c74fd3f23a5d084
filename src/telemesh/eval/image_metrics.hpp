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

// Anti-aliased comparison of rendered views: `out` is `in` shrunk by an integer `factor` with a
// box filter (the mean of each factor x factor block; a partial last row or column is dropped).
// With a mask: `mask_out` is 255 where every pixel of the block is selected, else 0, and colours
// average the whole block regardless. Precondition: factor >= 1; the mask empty or as large as
// `in`.
void BoxDownsample(ImageView<const Rgb8> in, int factor, ColorImage& out);
void BoxDownsampleMask(ImageView<const std::uint8_t> mask, int factor, MaskImage& mask_out);

}  // namespace telemesh::eval
