#include "telemesh/eval/image_metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace telemesh::eval {
namespace {

TEST(Psnr, KnownErrorGivesKnownDecibels) {
  ColorImage a(10, 10, Rgb8{100, 100, 100});
  ColorImage b(10, 10, Rgb8{110, 100, 90});  // squared errors 100, 0, 100: MSE 200/3
  const double expected = 10 * std::log10(255.0 * 255.0 / (200.0 / 3.0));
  EXPECT_NEAR(*Psnr(a.view(), b.view()), expected, 1e-12);
  EXPECT_TRUE(std::isinf(*Psnr(a.view(), a.view())));
}

TEST(Psnr, MaskSelectsPixels) {
  ColorImage a(4, 1, Rgb8{0, 0, 0});
  ColorImage b = a;
  b(3, 0) = {255, 255, 255};
  MaskImage mask(4, 1, 255);
  mask(3, 0) = 0;
  EXPECT_TRUE(std::isinf(*Psnr(a.view(), b.view(), mask.view())));
  EXPECT_NEAR(*Psnr(a.view(), b.view()), 10 * std::log10(4.0), 1e-12);
  EXPECT_EQ(Psnr(a.view(), ColorImage(3, 1).view()).error().message, "images are 4 x 1 and 3 x 1");
}

}  // namespace
}  // namespace telemesh::eval
