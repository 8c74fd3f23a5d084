// The views texture at lower resolution for smaller streams: crop rects in the tiled texture, and
// block means that keep a UV's colour.
#include <gtest/gtest.h>

#include "telemesh/texture/view_texture.hpp"

namespace telemesh::texture {
namespace {

TEST(CropRects, OffsetByTileAndScaledOutward) {
  TileLayout layout{100, 50, 2, 2};
  std::vector<TextureCrop> crops = {{0, {10, 5, 21, 17}}, {3, {0, 0, 100, 50}}, {1, {}}};
  std::vector<PixelRect> rects;
  CropRectsInTexture(crops, layout, 1, rects);
  ASSERT_EQ(rects.size(), 3u);
  EXPECT_EQ(rects[0], (PixelRect{10, 5, 21, 17}));
  EXPECT_EQ(rects[1], (PixelRect{100, 50, 200, 100}));
  EXPECT_TRUE(rects[2].empty());
  CropRectsInTexture(crops, layout, 4, rects);
  EXPECT_EQ(rects[0], (PixelRect{2, 1, 6, 5}));  // [10, 21) / 4 outward = [2, 6)
  EXPECT_EQ(rects[1], (PixelRect{25, 12, 50, 25}));
}

TEST(DownsampleTexture, BlockMeansInsideTheRectsBlackOutside) {
  ColorImage tex(9, 6);
  for (int y = 0; y < 6; ++y) {
    for (int x = 0; x < 9; ++x) {
      tex(x, y) = Rgb8{static_cast<std::uint8_t>(10 * x), static_cast<std::uint8_t>(20 * y), 7};
    }
  }
  const std::vector<PixelRect> rects = {{0, 0, 2, 3}};
  ColorImage out;
  DownsampleTexture(tex, 2, rects, out);
  ASSERT_EQ(out.width(), 5);
  ASSERT_EQ(out.height(), 3);
  // Texel (1, 1) is the mean of source pixels x 2..3, y 2..3.
  EXPECT_EQ(out(1, 1), (Rgb8{25, 50, 7}));
  EXPECT_EQ(out(0, 2), (Rgb8{5, 90, 7}));
  // Outside the rects: black.
  EXPECT_EQ(out(2, 0), (Rgb8{0, 0, 0}));
  EXPECT_EQ(out(4, 2), (Rgb8{0, 0, 0}));
  // The texture's edge: the last column's block is one pixel wide.
  DownsampleTexture(tex, 2, std::vector<PixelRect>{{4, 0, 5, 1}}, out);
  EXPECT_EQ(out(4, 0), (Rgb8{80, 10, 7}));
}

}  // namespace
}  // namespace telemesh::texture
