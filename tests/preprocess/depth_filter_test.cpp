#include "telemesh/preprocess/depth_filter.hpp"

#include <gtest/gtest.h>

namespace telemesh::preprocess {
namespace {

TEST(FlyingPixels, EdgePixelsGoSurfacesStay) {
  // A 1 m foreground square on a 3 m background, with a column of flying pixels (2 m) along its
  // right edge.
  DepthImage d{Image<std::uint16_t>(64, 48, 3000), 1000.0f};
  for (int y = 10; y < 30; ++y)
    for (int x = 10; x < 30; ++x) d.raw(x, y) = 1000;
  for (int y = 10; y < 30; ++y) d.raw(30, y) = 2000;
  // A slanted plane: 5 mm steps between neighbours are a surface, not an edge.
  for (int x = 40; x < 60; ++x)
    for (int y = 0; y < 48; ++y) d.raw(x, y) = static_cast<std::uint16_t>(2000 + 5 * x);
  Image<std::uint16_t> scratch;
  const std::int64_t removed = RemoveFlyingPixels(d, {}, scratch, Parallel(2));
  for (int y = 10; y < 30; ++y) EXPECT_EQ(d.raw(30, y), 0) << y;  // the flying column is gone
  EXPECT_EQ(d.raw(20, 20), 1000);                                 // inside the square stays
  EXPECT_EQ(d.raw(5, 5), 3000);                                   // the background stays
  EXPECT_EQ(d.raw(50, 20), 2000 + 5 * 50);                        // the slanted plane stays
  for (int x = 41; x < 59; ++x)
    for (int y = 0; y < 48; ++y)
      ASSERT_NE(d.raw(x, y), 0) << x << "," << y;  // no step inside the slant is an edge
  EXPECT_EQ(removed, 24);  // the flying column and the square's four corners (ambiguous diagonally)
  // The square's own border and the background beside it are surfaces ending, not flying.
  for (int y = 11; y < 29; ++y) {
    EXPECT_EQ(d.raw(10, y), 1000) << y;
    EXPECT_EQ(d.raw(29, y), 1000) << y;
    EXPECT_EQ(d.raw(9, y), 3000) << y;
    EXPECT_EQ(d.raw(31, y), 3000) << y;
  }
}

TEST(FlyingPixels, HolesAreNotEdges) {
  DepthImage d{Image<std::uint16_t>(16, 16, 1500), 1000.0f};
  d.raw(8, 8) = 0;
  Image<std::uint16_t> scratch;
  EXPECT_EQ(RemoveFlyingPixels(d, {}, scratch, Parallel(2)), 0);
  EXPECT_EQ(d.raw(7, 8), 1500);
}

}  // namespace
}  // namespace telemesh::preprocess
