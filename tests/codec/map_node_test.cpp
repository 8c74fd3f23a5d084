// Fleet map nodes and robots' state (codec/map_node.hpp): every part round-trips exactly (zlib and
// raw), the layout is the documented one, and malformed payloads are refused naming the field and
// value.
#include "telemesh/codec/map_node.hpp"

#include <cmath>
#include <cstring>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "telemesh/core/image.hpp"
#include "telemesh/core/little_endian.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::codec {
namespace {

using ::testing::HasSubstr;

MapNode SampleNode() {
  MapNode n;
  n.ix = -3;
  n.iy = 12;
  n.size_m = 12.7f;
  n.node_version = 41;
  n.origin_z = 519.25;
  for (int i = 0; i < 50; ++i) {
    const float f = static_cast<float>(i);
    n.point_xyz.insert(n.point_xyz.end(), {0.25f * f, 12.7f - 0.2f * f, std::sin(f)});
    n.point_rgb.insert(n.point_rgb.end(),
                       {static_cast<std::uint8_t>(5 * i), 100, static_cast<std::uint8_t>(255 - i)});
  }
  ColorImage tex(16, 16);
  for (std::size_t i = 0; i < tex.size(); ++i) {
    tex.data()[i] = {static_cast<std::uint8_t>(i), 80, static_cast<std::uint8_t>(3 * i)};
  }
  n.texture_jpeg = *io::EncodeJpeg(tex.view(), 80);
  // A 3 x 3 vertex grid, two triangles per cell, counter-clockwise from above.
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 3; ++i) {
      const float x = 6.35f * static_cast<float>(i), y = 6.35f * static_cast<float>(j);
      n.vertices.insert(n.vertices.end(),
                        {x, y, 0.1f * static_cast<float>(i * j), x / 12.7f, 1.0f - y / 12.7f});
    }
  }
  for (std::uint32_t j = 0; j < 2; ++j) {
    for (std::uint32_t i = 0; i < 2; ++i) {
      const std::uint32_t a = j * 3 + i;
      n.indices.insert(n.indices.end(), {a, a + 1, a + 4, a, a + 4, a + 3});
    }
  }
  return n;
}

void ExpectSame(const MapNode& a, const MapNode& b) {
  EXPECT_EQ(a.ix, b.ix);
  EXPECT_EQ(a.iy, b.iy);
  EXPECT_EQ(a.size_m, b.size_m);
  EXPECT_EQ(a.node_version, b.node_version);
  EXPECT_EQ(a.origin_z, b.origin_z);
  EXPECT_EQ(a.removed, b.removed);
  EXPECT_EQ(a.point_xyz, b.point_xyz);
  EXPECT_EQ(a.point_rgb, b.point_rgb);
  EXPECT_EQ(a.texture_jpeg, b.texture_jpeg);
  EXPECT_EQ(a.vertices, b.vertices);
  EXPECT_EQ(a.indices, b.indices);
}

TEST(MapNode, RoundTripsEveryPartWithZlibAndRaw) {
  const MapNode n = SampleNode();
  for (bool compress : {true, false}) {
    std::vector<std::uint8_t> bytes;
    ASSERT_TRUE(WriteMapNode(n, bytes, {.compress = compress}).has_value());
    EXPECT_EQ(FleetPayloadMagic(bytes), kMapNodeMagic);
    EXPECT_EQ(Load32(bytes.data() + 20), 4u);  // part_count
    MapNode back;
    back.point_xyz = {1, 2, 3};  // stale contents are replaced
    const Status s = DecodeMapNode(bytes, back);
    ASSERT_TRUE(s.has_value()) << s.error().message;
    ExpectSame(n, back);
  }
}

TEST(MapNode, LayoutIsTheDocumentedOne) {
  MapNode n = SampleNode();
  n.texture_jpeg.clear();
  n.vertices.clear();
  n.indices.clear();
  std::vector<std::uint8_t> b;
  ASSERT_TRUE(WriteMapNode(n, b, {.compress = false}).has_value());
  ASSERT_EQ(b.size(), 40u + 12u + 4u + 15u * 50u);
  EXPECT_EQ(std::memcmp(b.data(), "TMND", 4), 0);
  EXPECT_EQ(b[4], 1);
  EXPECT_EQ(static_cast<std::int32_t>(Load32(b.data() + 8)), -3);
  EXPECT_EQ(Load32(b.data() + 12), 12u);
  EXPECT_EQ(Load64(b.data() + 24), 41u);
  double z;
  const std::uint64_t u = Load64(b.data() + 32);
  std::memcpy(&z, &u, 8);
  EXPECT_EQ(z, 519.25);
  EXPECT_EQ(b[40], 1);  // kind points
  EXPECT_EQ(b[41], 0);  // none
  EXPECT_EQ(Load32(b.data() + 44), 4u + 15u * 50u);
  EXPECT_EQ(Load32(b.data() + 52), 50u);  // n
  // The colours follow all coordinates.
  EXPECT_EQ(b[56 + 12 * 50], 0);
  EXPECT_EQ(b[56 + 12 * 50 + 3], 5);
}

TEST(MapNode, RemovedNodeHasNoParts) {
  MapNode n;
  n.ix = 4;
  n.removed = true;
  std::vector<std::uint8_t> b;
  ASSERT_TRUE(WriteMapNode(n, b).has_value());
  EXPECT_EQ(b.size(), kMapNodeHeaderSize);
  MapNode back;
  ASSERT_TRUE(DecodeMapNode(b, back).has_value());
  EXPECT_TRUE(back.removed);
  n.point_xyz = {1, 2, 3};
  n.point_rgb = {1, 2, 3};
  EXPECT_THAT(WriteMapNode(n, b).error().message, HasSubstr("removed node carries parts"));
}

TEST(MapNode, EncoderRefusesInconsistentNodes) {
  std::vector<std::uint8_t> b;
  MapNode n = SampleNode();
  n.indices.back() = 9;
  EXPECT_THAT(WriteMapNode(n, b).error().message, HasSubstr("is not below the vertex count 9"));
  n = SampleNode();
  n.size_m = 0;
  EXPECT_THAT(WriteMapNode(n, b).error().message, HasSubstr("size_m 0"));
  n = SampleNode();
  n.point_rgb.pop_back();
  EXPECT_EQ(WriteMapNode(n, b).error().code, ErrorCode::kInvalidArgument);
  n = SampleNode();
  n.texture_jpeg[0] = 0;
  EXPECT_THAT(WriteMapNode(n, b).error().message, HasSubstr("SOI"));
}

std::string DecodeError(const std::vector<std::uint8_t>& b) {
  MapNode out;
  const Status s = DecodeMapNode(b, out);
  return s.has_value() ? "ok" : s.error().message;
}

TEST(MapNode, DecoderNamesTheFieldAndValue) {
  std::vector<std::uint8_t> good;
  ASSERT_TRUE(WriteMapNode(SampleNode(), good, {.compress = false}).has_value());
  ASSERT_EQ(DecodeError(good), "ok");
  auto b = good;
  b[0] = 'X';
  EXPECT_THAT(DecodeError(b), HasSubstr("magic: 0x444E4D58"));
  b = good;
  b[4] = 2;
  EXPECT_THAT(DecodeError(b), HasSubstr("version: 2 is not 1"));
  b = good;
  Store32(b.data() + 20, 5);
  EXPECT_THAT(DecodeError(b), HasSubstr("part_count: 5 is not 0-4"));
  b = good;
  b[40] = 9;
  EXPECT_THAT(DecodeError(b), HasSubstr("kind: 9 is not 1-4"));
  b = good;
  b[41] = 7;
  EXPECT_THAT(DecodeError(b), HasSubstr("points part: compression: 7"));
  b = good;
  Store32(b.data() + 44, 64u << 20 | 1);
  EXPECT_THAT(DecodeError(b), HasSubstr("raw_size: 67108865 exceeds"));
  b = good;
  b.push_back(0);
  EXPECT_THAT(DecodeError(b), HasSubstr("1 trailing bytes"));
  b = good;
  b.resize(b.size() - 1);
  EXPECT_THAT(DecodeError(b), HasSubstr("stored_size"));
  // The points' count n disagrees with raw_size.
  b = good;
  Store32(b.data() + 52, 51);
  EXPECT_THAT(DecodeError(b), HasSubstr("points part: count 51 needs 769 bytes, raw_size is 754"));
  // The last index points past the vertices.
  b = good;
  Store32(b.data() + b.size() - 4, 9);
  EXPECT_THAT(DecodeError(b), HasSubstr("indices[23]: 9 is not below the vertex count 9"));
  // A NaN coordinate.
  b = good;
  Store32(b.data() + 56, 0x7FC0'0000u);
  EXPECT_THAT(DecodeError(b), HasSubstr("points[0]: nan is not finite"));
  // A texture marked zlib.
  b = good;
  const std::size_t tex = 40 + 12 + 4 + 15 * 50;
  ASSERT_EQ(b[tex], 2);
  b[tex + 1] = 1;
  EXPECT_THAT(DecodeError(b), HasSubstr("texture part: compression: 1 is not allowed"));
  // The points part listed twice: the texture's header relabelled.
  b = good;
  b[tex] = 1;
  EXPECT_THAT(DecodeError(b), HasSubstr("kind 1 (points) is listed twice"));
  // Every truncation is refused, none reads past the end.
  for (std::size_t n = 0; n < good.size(); ++n) {
    std::vector<std::uint8_t> cut(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n));
    EXPECT_NE(DecodeError(cut), "ok") << n;
  }
}

TEST(MapNode, ZlibStreamThatLiesAboutItsSizeIsRefused) {
  std::vector<std::uint8_t> good;
  ASSERT_TRUE(WriteMapNode(SampleNode(), good).has_value());
  auto b = good;
  Store32(b.data() + 44, Load32(b.data() + 44) + 1);  // raw_size one more than the stream holds
  EXPECT_THAT(DecodeError(b), HasSubstr("points part: zlib stream"));
  b = good;
  b[40 + 12 + 5] ^= 0x55;  // inside the first zlib stream
  EXPECT_NE(DecodeError(b), "ok");
}

TEST(FleetRobots, RoundTripsAndChecks) {
  const std::vector<FleetRobotState> robots = {{0, 12.5, 1.0, -2.0, 519.0, 0.25},
                                               {7, 12.6, -100.5, 40.25, 520.5, -3.0}};
  std::vector<std::uint8_t> b;
  ASSERT_TRUE(WriteFleetRobots(robots, b).has_value());
  ASSERT_EQ(b.size(), 12u + 2 * 48u);
  EXPECT_EQ(FleetPayloadMagic(b), kFleetRobotsMagic);
  EXPECT_EQ(Load32(b.data() + 12 + 48), 7u);
  std::vector<FleetRobotState> back;
  ASSERT_TRUE(ParseFleetRobots(b, back).has_value());
  EXPECT_EQ(back, robots);
  auto c = b;
  Store32(c.data() + 8, 3);
  EXPECT_THAT(ParseFleetRobots(c, back).error().message,
              HasSubstr("robot_count: 3 robots need 156 bytes, the payload has 108"));
  c = b;
  Store32(c.data() + 8, 5000);
  EXPECT_THAT(ParseFleetRobots(c, back).error().message, HasSubstr("robot_count: 5000 exceeds"));
  c = b;
  Store64(c.data() + 12 + 16, 0x7FF0'0000'0000'0000ull);
  EXPECT_THAT(ParseFleetRobots(c, back).error().message, HasSubstr("robots[0].x: inf"));
  c = b;
  c[0] = 0;
  EXPECT_THAT(ParseFleetRobots(c, back).error().message, HasSubstr("magic"));
}

}  // namespace
}  // namespace telemesh::codec
