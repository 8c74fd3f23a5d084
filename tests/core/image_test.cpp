#include "telemesh/core/image.hpp"

#include <gtest/gtest.h>

namespace telemesh {
namespace {

TEST(Image, PixelsAreRowMajorAndPacked) {
  Image<std::uint16_t> img(4, 3);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) img(x, y) = static_cast<std::uint16_t>(10 * y + x);
  EXPECT_EQ(img.stride(), 4);
  EXPECT_EQ(img.size(), 12u);
  EXPECT_EQ(img.data()[4 * 2 + 3], 23);
  EXPECT_EQ(img.Row(1)[2], 12);
  EXPECT_TRUE(img.Contains(3, 2));
  EXPECT_FALSE(img.Contains(4, 0));
  EXPECT_FALSE(img.Contains(0, 3));
  EXPECT_FALSE(img.Contains(-1, 0));
}

TEST(Image, SubViewSharesPixelsWithTheParentStride) {
  Image<std::uint8_t> img(8, 6, 0);
  ImageView<std::uint8_t> sub = img.view().Sub(2, 1, 3, 4);
  EXPECT_EQ(sub.width(), 3);
  EXPECT_EQ(sub.height(), 4);
  EXPECT_EQ(sub.stride(), 8);
  sub(2, 3) = 77;  // parent pixel (4, 4)
  EXPECT_EQ(img(4, 4), 77);
  EXPECT_EQ(sub.Row(3).size(), 3u);
  EXPECT_EQ(&sub.Row(3)[2], &img(4, 4));
  EXPECT_FALSE(sub.Contains(3, 0));
  // A sub-view of a sub-view keeps the original stride.
  ImageView<std::uint8_t> subsub = sub.Sub(1, 1, 2, 2);
  EXPECT_EQ(subsub.stride(), 8);
  EXPECT_EQ(&subsub(1, 2), &img(4, 4));
  ImageView<const std::uint8_t> ro = subsub;
  EXPECT_EQ(ro(1, 2), 77);
}

TEST(Image, ViewOverForeignBufferWithPadding) {
  std::vector<float> buf(5 * 3, -1.0f);  // 3 rows of 4 pixels with one padding element each
  ImageView<float> v(buf.data(), 4, 3, 5);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) v(x, y) = static_cast<float>(y);
  EXPECT_EQ(buf[4], -1.0f);  // padding untouched
  EXPECT_EQ(buf[9], -1.0f);
  EXPECT_EQ(buf[10], 2.0f);
}

TEST(Image, AllocateRefusesAbsurdSizes) {
  auto ok = Image<std::uint16_t>::Allocate(640, 480);
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->width(), 640);
  auto huge = Image<std::uint16_t>::Allocate(1000000000, 1000000000);
  ASSERT_FALSE(huge);
  EXPECT_EQ(huge.error().code, ErrorCode::kOutOfRange);
  EXPECT_EQ(huge.error().message,
            "image of 1000000000 x 1000000000 pixels exceeds the limit of 2^28 pixels");
  EXPECT_FALSE(Image<std::uint8_t>::Allocate(-1, 10));
}

TEST(Image, ResizeReusesTheAllocation) {
  Image<Rgb8> img(64, 64);
  const Rgb8* before = img.data();
  img.Resize(32, 32);
  EXPECT_EQ(img.data(), before);
  EXPECT_EQ(img.width(), 32);
  EXPECT_EQ(img.size(), 32u * 32u);
}

TEST(Image, DepthUnitsToMetres) {
  DepthImage d{Image<std::uint16_t>(2, 1), 5000.0f};
  d.raw(0, 0) = 5000;
  d.raw(1, 0) = 12345;
  EXPECT_FLOAT_EQ(d.MetresAt(0, 0), 1.0f);
  DepthImageM m;
  d.ToMetres(m);
  EXPECT_EQ(m.width(), 2);
  EXPECT_FLOAT_EQ(m(1, 0), 2.469f);
}

}  // namespace
}  // namespace telemesh
