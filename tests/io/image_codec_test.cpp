#include "telemesh/io/image_codec.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"

namespace telemesh::io {
namespace {

Image<std::uint16_t> RandomDepth(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(0, 65535);
  Image<std::uint16_t> img(w, h);
  for (auto& p : img.pixels()) p = static_cast<std::uint16_t>(d(rng));
  return img;
}

ColorImage Gradient(int w, int h) {
  ColorImage img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      img(x, y) = {static_cast<std::uint8_t>(x * 255 / w), static_cast<std::uint8_t>(y * 255 / h),
                   static_cast<std::uint8_t>((x + y) * 255 / (w + h))};
  return img;
}

TEST(Png, Depth16RoundTripIsExact) {
  const auto depth = RandomDepth(512, 424, 1);
  for (int level : {1, 6}) {
    auto bytes = EncodePng(depth.view(), level);
    ASSERT_TRUE(bytes) << bytes.error().message;
    auto back = DecodePngGray16(*bytes);
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(*back, depth);
  }
}

TEST(Png, RgbAndMaskRoundTripsAreExact) {
  const ColorImage rgb = Gradient(97, 53);
  auto rgb_back = DecodePngRgb(*EncodePng(rgb.view()));
  ASSERT_TRUE(rgb_back);
  EXPECT_EQ(*rgb_back, rgb);
  Image<std::uint8_t> mask(31, 17);
  for (std::size_t i = 0; i < mask.size(); ++i)
    mask.data()[i] = static_cast<std::uint8_t>(i % 7 == 0 ? 255 : i % 6);
  auto mask_back = DecodePngGray8(*EncodePng(mask.view()));
  ASSERT_TRUE(mask_back);
  EXPECT_EQ(*mask_back, mask);
}

TEST(Png, SubViewWithStrideEncodesOnlyItsPixels) {
  const auto depth = RandomDepth(64, 64, 2);
  ImageView<const std::uint16_t> sub = depth.view().Sub(5, 7, 20, 9);
  auto back = DecodePngGray16(*EncodePng(sub));
  ASSERT_TRUE(back);
  ASSERT_EQ(back->width(), 20);
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 20; ++x) ASSERT_EQ((*back)(x, y), sub(x, y));
}

TEST(Png, CorruptInputIsAnErrorNotACrash) {
  auto bytes = *EncodePng(RandomDepth(64, 48, 3).view());
  EXPECT_EQ(DecodePng({}).error().message, "not a PNG file (bad signature)");
  // Truncated in the middle of the data.
  std::vector<std::uint8_t> truncated(bytes.begin(),
                                      bytes.begin() + static_cast<long>(bytes.size() / 2));
  auto r = DecodePng(truncated);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(r.error().message.find("truncated"), std::string::npos) << r.error().message;
  // A header claiming 10^9 x 10^9 pixels (IHDR width/height at bytes 16..23; the CRC is now wrong
  // too).
  std::vector<std::uint8_t> huge = bytes;
  for (int i = 16; i < 24; ++i) huge[static_cast<std::size_t>(i)] = 0x3B;
  auto h = DecodePng(huge);
  ASSERT_FALSE(h);
  EXPECT_EQ(h.error().code, ErrorCode::kOutOfRange);
  EXPECT_THAT(h.error().message,
              ::testing::HasSubstr("PNG header says 993737531 x 993737531 pixels"));
  // 8-bit file where depth is expected.
  auto gray8 = *EncodePng(Image<std::uint8_t>(4, 4).view());
  EXPECT_EQ(DecodePngGray16(gray8).error().message,
            "expected a 16-bit gray PNG, found 1 channel(s) at 8 bits");
}

TEST(Jpeg, RoundTripKeepsTheImageWithinJpegError) {
  const ColorImage rgb = Gradient(320, 240);
  auto bytes = EncodeJpeg(rgb.view(), 95);
  ASSERT_TRUE(bytes);
  auto back = DecodeJpeg(*bytes);
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->width(), 320);
  double se = 0;
  const auto* a = reinterpret_cast<const std::uint8_t*>(rgb.data());
  const auto* b = reinterpret_cast<const std::uint8_t*>(back->data());
  for (std::size_t i = 0; i < rgb.size() * 3; ++i) se += (a[i] - b[i]) * (a[i] - b[i]);
  const double psnr = 10 * std::log10(255.0 * 255.0 / (se / static_cast<double>(rgb.size() * 3)));
  EXPECT_GT(psnr, 35.0);
  EXPECT_EQ(DecodeJpeg(std::vector<std::uint8_t>{1, 2, 3, 4}).error().message,
            "not a JPEG file (no SOI marker)");
  std::vector<std::uint8_t> cut(bytes->begin(), bytes->begin() + 300);
  // A cut JPEG decodes its top part or fails cleanly; it never crashes or reads past the buffer.
  (void)DecodeJpeg(cut);
}

TEST(ImageFiles, ErrorsNameTheFile) {
  telemesh::testing::ScratchDir dir;
  const auto path = dir.path() / "depth" / "000000.png";
  const auto depth = RandomDepth(16, 8, 4);
  ASSERT_TRUE(WriteDepthPng(path, depth.view()));
  EXPECT_EQ(*ReadDepthPng(path), depth);
  auto missing = ReadDepthPng(dir.path() / "nope.png");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
  EXPECT_NE(missing.error().message.find("nope.png"), std::string::npos);
  ASSERT_TRUE(WriteFileAtomic(dir.path() / "bad.png", std::string_view("\x89PNG\r\n\x1a\nxx")));
  auto bad = ReadDepthPng(dir.path() / "bad.png");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message.rfind((dir.path() / "bad.png").string() + ": bad PNG header", 0),
            0u)
      << bad.error().message;
}

TEST(ImageFiles, ReadsRealDatasetImages) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  auto depth = ReadDepthPng(dir / "frame-000000.depth.png");
  ASSERT_TRUE(depth) << depth.error().message;
  EXPECT_EQ(depth->width(), 640);
  EXPECT_EQ(depth->height(), 480);
  auto color = ReadColorImage(dir / "frame-000000.color.jpg");
  ASSERT_TRUE(color) << color.error().message;
  EXPECT_EQ(color->width(), 640);
}

}  // namespace
}  // namespace telemesh::io
