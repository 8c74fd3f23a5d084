// 16-bit TIFF and PGM depth: round trips through every TIFF layout telemesh writes, every rejection
// naming the file and the field, and dataset folders (TUM-like with PGM depth, PCL's image-grabber
// layout with TIFF depth) opening through OpenSource.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include <fmt/format.h>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/info.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

Image<std::uint16_t> RandomDepth(int w, int h, unsigned seed, int max = 65535) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(0, max);
  Image<std::uint16_t> img(w, h);
  for (auto& p : img.pixels()) p = static_cast<std::uint16_t>(d(rng));
  return img;
}

// A smooth ramp, as depth of a wall: compressible.
Image<std::uint16_t> RampDepth(int w, int h) {
  Image<std::uint16_t> img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img(x, y) = static_cast<std::uint16_t>(800 + 3 * x + 2 * y);
  return img;
}

ColorImage RandomColor(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(0, 255);
  ColorImage img(w, h);
  for (auto& p : img.pixels())
    p = {static_cast<std::uint8_t>(d(rng)), static_cast<std::uint8_t>(d(rng)),
         static_cast<std::uint8_t>(d(rng))};
  return img;
}

std::string CompressionName(TiffCompression c) {
  switch (c) {
    case TiffCompression::kNone:
      return "none";
    case TiffCompression::kLzw:
      return "lzw";
    case TiffCompression::kDeflate:
      return "deflate";
    case TiffCompression::kPackBits:
      return "packbits";
  }
  return "?";
}

constexpr TiffCompression kCompressions[] = {TiffCompression::kNone, TiffCompression::kLzw,
                                             TiffCompression::kDeflate, TiffCompression::kPackBits};

// Classic little-endian TIFF: sets the value of a SHORT or LONG tag in the first IFD (the tag must
// be there and hold one value).
void SetTag(std::vector<std::uint8_t>& b, std::uint16_t tag, std::uint32_t value) {
  ASSERT_GE(b.size(), 8u);
  ASSERT_EQ(b[0], 'I');
  auto u16 = [&](std::size_t o) { return static_cast<std::uint16_t>(b[o] | (b[o + 1] << 8)); };
  const std::size_t ifd = b[4] | (b[5] << 8) | (b[6] << 16) | (std::size_t{b[7]} << 24);
  const std::uint16_t n = u16(ifd);
  for (std::uint16_t i = 0; i < n; ++i) {
    const std::size_t e = ifd + 2 + 12 * std::size_t{i};
    if (u16(e) != tag) continue;
    const std::uint16_t type = u16(e + 2);
    if (type == 3) {  // SHORT
      b[e + 8] = static_cast<std::uint8_t>(value);
      b[e + 9] = static_cast<std::uint8_t>(value >> 8);
    } else {  // LONG
      for (int k = 0; k < 4; ++k) b[e + 8 + k] = static_cast<std::uint8_t>(value >> (8 * k));
    }
    return;
  }
  FAIL() << "tag " << tag << " not in the IFD";
}

// ------------------------------------------------------------------------------------------------
// TIFF

TEST(Tiff, Depth16RoundTripEveryCompressionByteOrderAndLayout) {
  const auto depth = RandomDepth(37, 23, 7);  // odd sizes: partial strips and tiles
  struct Layout {
    const char* name;
    int tile, rows;
  };
  for (TiffCompression c : kCompressions) {
    for (bool big : {false, true}) {
      for (Layout l :
           {Layout{"strips", 0, 0}, Layout{"row strips", 0, 1}, Layout{"tiles", 16, 0}}) {
        SCOPED_TRACE(fmt::format("{} {} {}", CompressionName(c), big ? "MM" : "II", l.name));
        TiffWriteOptions o;
        o.compression = c;
        o.big_endian = big;
        o.tile_size = l.tile;
        o.rows_per_strip = l.rows;
        auto bytes = EncodeTiff(depth.view(), o);
        ASSERT_TRUE(bytes) << bytes.error().message;
        EXPECT_EQ((*bytes)[0], big ? 'M' : 'I');
        auto back = DecodeTiffGray16(*bytes);
        ASSERT_TRUE(back) << back.error().message;
        EXPECT_EQ(*back, depth);
      }
    }
  }
}

TEST(Tiff, CompressionShrinksSmoothDepth) {
  const auto depth = RampDepth(160, 120);
  std::size_t none = 0;
  for (TiffCompression c : kCompressions) {
    TiffWriteOptions o;
    o.compression = c;
    auto bytes = EncodeTiff(depth.view(), o);
    ASSERT_TRUE(bytes) << bytes.error().message;
    ASSERT_EQ(*DecodeTiffGray16(*bytes), depth);
    if (c == TiffCompression::kNone) {
      none = bytes->size();
      EXPECT_GE(none, 160u * 120u * 2u);
    } else if (c != TiffCompression::kPackBits) {  // PackBits finds no runs in a ramp
      EXPECT_LT(bytes->size(), none / 4) << CompressionName(c);
    }
  }
}

TEST(Tiff, DecodesIntoAReusedImageAndFlipsBottomLeftOrientation) {
  const auto depth = RandomDepth(20, 10, 3);
  TiffWriteOptions o;
  o.compression = TiffCompression::kNone;
  auto bytes = EncodeTiff(depth.view(), o);
  ASSERT_TRUE(bytes);
  Image<std::uint16_t> reused(64, 64, 1);
  ASSERT_TRUE(DecodeTiffGray16Into(*bytes, reused));
  EXPECT_EQ(reused, depth);
  SetTag(*bytes, 274, 4);  // Orientation: bottom-left
  auto flipped = DecodeTiffGray16(*bytes);
  ASSERT_TRUE(flipped) << flipped.error().message;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 20; ++x) ASSERT_EQ((*flipped)(x, y), depth(x, 9 - y));
}

TEST(Tiff, ColourRoundTripStripsAndTiles) {
  const auto color = RandomColor(33, 17, 5);
  for (int tile : {0, 16}) {
    TiffWriteOptions o;
    o.compression = TiffCompression::kLzw;
    o.tile_size = tile;
    auto bytes = EncodeTiff(color.view(), o);
    ASSERT_TRUE(bytes) << bytes.error().message;
    auto back = DecodeTiffRgb(*bytes);
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(*back, color);
  }
  // 16-bit gray reads as depth, not colour; colour does not read as depth.
  auto rgb = EncodeTiff(color.view());
  auto r = DecodeTiffGray16(*rgb);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kUnsupported);
  EXPECT_THAT(r.error().message, HasSubstr("SamplesPerPixel 3"));
  auto g = DecodeTiffRgb(*EncodeTiff(RampDepth(8, 8).view()));
  ASSERT_FALSE(g);
  EXPECT_THAT(g.error().message, HasSubstr("BitsPerSample 16"));
}

// Each defect, in a file: the error names the file and the TIFF field with its value.
TEST(Tiff, RejectionsNameTheFileTheFieldAndTheValue) {
  telemesh::testing::ScratchDir tmp;
  TiffWriteOptions plain;
  plain.compression = TiffCompression::kNone;
  const auto good = *EncodeTiff(RampDepth(16, 8).view(), plain);
  const auto rgb = *EncodeTiff(RandomColor(16, 8, 1).view(), plain);
  const auto lzw = *EncodeTiff(RampDepth(16, 8).view(), TiffWriteOptions{TiffCompression::kLzw});
  struct Case {
    const char* file;
    std::vector<std::uint8_t> bytes;
    std::uint16_t tag;
    std::uint32_t value;
    bool color;
    std::vector<std::string> says;
  };
  const std::vector<Case> cases = {
      {"float.tiff", good, 339, 3, false, {"SampleFormat 3", "floating point"}},
      {"signed.tiff", good, 339, 2, false, {"SampleFormat 2", "signed"}},
      {"white.tiff", good, 262, 0, false, {"Photometric 0", "min-is-white"}},
      {"cmyk.tiff", good, 262, 5, false, {"Photometric 5", "CMYK"}},
      {"eight.tiff", good, 258, 8, false, {"BitsPerSample 8"}},
      {"jpeg.tiff", good, 259, 7, false, {"Compression 7", "JPEG"}},
      {"lzma.tiff", good, 259, 34925, false, {"Compression 34925"}},
      {"rotated.tiff", good, 274, 6, false, {"Orientation 6"}},
      {"zero.tiff", good, 256, 0, false, {"ImageWidth"}},
      {"huge.tiff", good, 257, 40000, false, {"ImageWidth x ImageLength 40000 x 40000"}},
      {"bomb.tiff", lzw, 257, 16000, false, {"cannot hold 16000 x 16000 pixels"}},
      {"planar.tiff", rgb, 284, 2, true, {"PlanarConfiguration 2", "separate"}},
      {"rgb.tiff", rgb, 0, 0, false, {"SamplesPerPixel 3"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    std::vector<std::uint8_t> b = c.bytes;
    if (c.tag != 0) SetTag(b, c.tag, c.value);
    if (c.tag == 257) SetTag(b, 256, c.value);  // both sides: more than 2^28 pixels
    const fs::path p = tmp.path() / c.file;
    ASSERT_TRUE(WriteFileAtomic(p, b));
    ::testing::internal::CaptureStderr();
    auto depth = ReadDepthImage(p);
    auto color = ReadColorImage(p);
    const std::string printed = ::testing::internal::GetCapturedStderr();
    EXPECT_EQ(printed, "") << "libtiff printed";
    ASSERT_FALSE(c.color ? color.has_value() : depth.has_value());
    const Error& e = c.color ? color.error() : depth.error();
    EXPECT_THAT(e.message, HasSubstr(c.file));
    for (const std::string& s : c.says) EXPECT_THAT(e.message, HasSubstr(s));
  }
}

TEST(Tiff, TruncatedAndForeignBytesAreErrorsNotCrashes) {
  telemesh::testing::ScratchDir tmp;
  for (TiffCompression c : kCompressions) {
    SCOPED_TRACE(CompressionName(c));
    TiffWriteOptions o;
    o.compression = c;
    auto bytes = *EncodeTiff(RandomDepth(64, 48, 2).view(), o);
    // libtiff writes the directory last: keep it, cut the pixel data that precedes it.
    std::vector<std::uint8_t> cut = bytes;
    for (std::size_t i = 8; i < cut.size() / 2; ++i) cut[i] = 0xA5;
    const fs::path p = tmp.path() / "cut.tiff";
    ASSERT_TRUE(WriteFileAtomic(p, cut));
    ::testing::internal::CaptureStderr();
    auto r = ReadDepthImage(p);
    EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
    // Scrambled uncompressed pixels are still pixels; the compressed codecs must notice.
    if (c == TiffCompression::kNone) continue;
    if (r) {
      EXPECT_NE(*r, *DecodeTiffGray16(bytes));  // decoded garbage, but within the image
    } else {
      EXPECT_THAT(r.error().message, HasSubstr("cut.tiff"));
    }
  }
  auto half = *EncodeTiff(RandomDepth(64, 48, 2).view(), TiffWriteOptions{TiffCompression::kNone});
  half.resize(half.size() / 2);
  auto r = DecodeTiffGray16(half);
  ASSERT_FALSE(r);
  auto not_tiff = DecodeTiffGray16(std::vector<std::uint8_t>{'G', 'I', 'F', '8', '9', 'a'});
  ASSERT_FALSE(not_tiff);
  EXPECT_THAT(not_tiff.error().message, HasSubstr("not a TIFF"));
}

// ------------------------------------------------------------------------------------------------
// PGM

std::vector<std::uint8_t> Bytes(std::string_view header, const Image<std::uint16_t>& img) {
  std::vector<std::uint8_t> b(header.begin(), header.end());
  for (std::uint16_t v : img.pixels()) {
    b.push_back(static_cast<std::uint8_t>(v >> 8));
    b.push_back(static_cast<std::uint8_t>(v & 0xFF));
  }
  return b;
}

TEST(Pgm, RoundTripsAtMaxval65535And4095BinaryAndPlain) {
  for (int maxval : {65535, 4095}) {
    const auto depth = RandomDepth(31, 9, 11, maxval);
    for (bool plain : {false, true}) {
      SCOPED_TRACE(fmt::format("maxval {} {}", maxval, plain ? "P2" : "P5"));
      auto bytes = EncodePgm(depth.view(), maxval, plain);
      ASSERT_TRUE(bytes) << bytes.error().message;
      EXPECT_EQ((*bytes)[1], plain ? '2' : '5');
      auto back = DecodePgm16(*bytes);
      ASSERT_TRUE(back) << back.error().message;
      EXPECT_EQ(*back, depth);  // raw values, not rescaled by maxval
    }
  }
}

TEST(Pgm, SamplesAreBigEndianAndCommentsAreSkipped) {
  Image<std::uint16_t> depth(3, 2);
  const std::uint16_t v[] = {1, 256, 4095, 0, 1000, 2};
  std::copy(std::begin(v), std::end(v), depth.data());
  auto b =
      Bytes("P5\n# written by a scanner\n# second comment\n3 # width\n 2\n#max\n4095\n", depth);
  auto back = DecodePgm16(b);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(*back, depth);
  auto enc = *EncodePgm(depth.view(), 4095);
  const std::string head = "P5\n3 2\n4095\n";
  ASSERT_EQ(std::string(enc.begin(), enc.begin() + static_cast<std::ptrdiff_t>(head.size())), head);
  EXPECT_EQ(enc[head.size() + 2], 1);  // 256: most significant byte first
  EXPECT_EQ(enc[head.size() + 3], 0);
  const std::string plain = "P2 # plain\n3 2\n65535\n1 256 4095\n0 1000 2\n";
  auto p = DecodePgm16(std::vector<std::uint8_t>(plain.begin(), plain.end()));
  ASSERT_TRUE(p) << p.error().message;
  EXPECT_EQ(*p, depth);
  // Reused allocation.
  Image<std::uint16_t> reused(100, 100);
  ASSERT_TRUE(DecodePgm16Into(b, reused));
  EXPECT_EQ(reused, depth);
}

TEST(Pgm, RejectionsNameTheFileAndTheField) {
  telemesh::testing::ScratchDir tmp;
  const Image<std::uint16_t> d(4, 3, 100);
  auto eight = std::string("P5\n4 3\n255\n") + std::string(12, '\x10');
  auto above = Bytes("P5\n4 3\n1000\n", d);
  above[above.size() - 2] = 0x13;  // pixel (3, 2) = 0x1364 = 4964
  auto cut = Bytes("P5\n4 3\n65535\n", d);
  cut.resize(cut.size() - 3);
  struct Case {
    const char* file;
    std::vector<std::uint8_t> bytes;
    std::vector<std::string> says;
  };
  auto s = [](std::string_view t) { return std::vector<std::uint8_t>(t.begin(), t.end()); };
  const std::vector<Case> cases = {
      {"eight.pgm", s(eight), {"maxval 255", "8-bit"}},
      {"above.pgm", above, {"pixel (3, 2)", "4964", "maxval 1000"}},
      {"cut.pgm", cut, {"truncated", "24 bytes"}},
      {"zero.pgm", s("P5\n0 3\n65535\n"), {"width x height 0 x 3"}},
      {"wide.pgm", s("P5\n70000 3\n65535\n"), {"70000"}},
      {"maxval.pgm", s("P5\n4 3\n70000\n"), {"maxval 70000"}},
      {"nomax.pgm", s("P5\n4 3\n"), {"maxval is missing"}},
      {"words.pgm", s("P5\nfour 3\n65535\n"), {"width is missing"}},
      {"magic.pgm", s("P4\n4 3\n"), {"P5"}},
      {"color.pgm", s("P6\n4 3\n65535\n"), {"PPM", "P6"}},
      {"plain.pgm", s("P2\n2 1\n65535\n7 x\n"), {"pixel (1, 0)", "missing"}},
      {"short.pgm", s("P2\n2 2\n65535\n7 8\n"), {"truncated", "2 x 2"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    const fs::path p = tmp.path() / c.file;
    ASSERT_TRUE(WriteFileAtomic(p, c.bytes));
    auto r = ReadDepthImage(p);
    ASSERT_FALSE(r);
    EXPECT_THAT(r.error().message, HasSubstr(c.file));
    for (const std::string& t : c.says) EXPECT_THAT(r.error().message, HasSubstr(t));
  }
}

TEST(Ppm, ColourRoundTripAndMaxvalScaling) {
  const auto color = RandomColor(7, 5, 9);
  auto back = DecodePpmRgb(*EncodePpm(color.view()));
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(*back, color);
  const char raster[] = {'\xFF', '\xFF', '\x80', '\x00', '\x00', '\x00'};
  const std::string wide = std::string("P6\n1 1\n65535\n") + std::string(raster, sizeof raster);
  auto w = DecodePpmRgb(std::vector<std::uint8_t>(wide.begin(), wide.end()));
  ASSERT_TRUE(w) << w.error().message;
  EXPECT_EQ((*w)(0, 0), (Rgb8{255, 128, 0}));
}

// ------------------------------------------------------------------------------------------------
// Files and folders

TEST(DepthFiles, ExtensionAndSignatureChooseTheDecoder) {
  telemesh::testing::ScratchDir tmp;
  const auto depth = RandomDepth(12, 7, 4);
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "a.tiff", *EncodeTiff(depth.view())));
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "b.TIF", *EncodeTiff(depth.view())));
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "c.pgm", *EncodePgm(depth.view())));
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "d.raw", *EncodeTiff(depth.view())));  // signature
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "e.dat", *EncodePgm(depth.view())));
  ASSERT_TRUE(WriteDepthPng(tmp.path() / "f.png", depth.view()));
  for (const char* n : {"a.tiff", "b.TIF", "c.pgm", "d.raw", "e.dat", "f.png"}) {
    SCOPED_TRACE(n);
    auto r = ReadDepthImage(tmp.path() / n);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_EQ(*r, depth);
    auto old_name = ReadDepthPng(tmp.path() / n);  // the older name reads every format too
    ASSERT_TRUE(old_name);
    EXPECT_EQ(*old_name, depth);
  }
  const auto color = RandomColor(12, 7, 4);
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "c.tiff", *EncodeTiff(color.view())));
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "c.ppm", *EncodePpm(color.view())));
  for (const char* n : {"c.tiff", "c.ppm"}) {
    auto r = ReadColorImage(tmp.path() / n);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_EQ(*r, color);
  }
  // telemesh info on single files.
  auto info = DescribePath(tmp.path() / "a.tiff");
  ASSERT_TRUE(info) << info.error().message;
  EXPECT_EQ(info->kind, "depth_image");
  EXPECT_EQ(info->format, "tiff");
  EXPECT_EQ(info->width, 12);
  EXPECT_EQ(info->bit_depth, 16);
  auto pgm_info = DescribePath(tmp.path() / "c.pgm");
  ASSERT_TRUE(pgm_info) << pgm_info.error().message;
  EXPECT_EQ(pgm_info->kind, "depth_image");
  EXPECT_EQ(pgm_info->format, "pgm");
  auto color_info = DescribePath(tmp.path() / "c.tiff");
  ASSERT_TRUE(color_info) << color_info.error().message;
  EXPECT_EQ(color_info->kind, "image");
  EXPECT_EQ(color_info->height, 7);
}

TEST(DepthFolders, TumLayoutWithPgmDepth) {
  telemesh::testing::ScratchDir tmp;
  const auto& d = tmp.path();
  std::string rgb_txt, depth_txt;
  std::vector<Image<std::uint16_t>> depths;
  for (int i = 0; i < 3; ++i) {
    depths.push_back(RandomDepth(16, 12, 20 + static_cast<unsigned>(i), 20000));
    ASSERT_TRUE(WriteFileAtomic(d / fmt::format("depth/{}.pgm", i), *EncodePgm(depths[i].view())));
    ASSERT_TRUE(WriteColorImage(d / fmt::format("rgb/{}.png", i), RandomColor(16, 12, 1).view()));
    depth_txt += fmt::format("200.{}00000 depth/{}.pgm\n", i, i);
    rgb_txt += fmt::format("200.{}01000 rgb/{}.png\n", i, i);
  }
  ASSERT_TRUE(WriteFileAtomic(d / "rgb.txt", std::string_view(rgb_txt)));
  ASSERT_TRUE(WriteFileAtomic(d / "depth.txt", std::string_view(depth_txt)));
  auto s = OpenSourceWithMeta(d);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "tum");
  ASSERT_EQ(s->source->size(), 3);
  const SensorCalibration& cal = s->source->rig().sensors.at(0);
  EXPECT_EQ(cal.depth_units_per_m, 5000.0f);
  EXPECT_EQ(cal.depth_camera.intrinsics.width, 16);
  EXPECT_EQ(cal.depth_camera.intrinsics.fx, 525.0);
  FrameSet set;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(*s->source->Next(set));
    EXPECT_EQ(set.t_ns, 200'000'000'000 + i * 100'000'000LL);
    EXPECT_EQ(set.frames[0].depth.raw, depths[static_cast<std::size_t>(i)]);
  }
}

// What PCL's recorders write: frame_<boost ISO time>_depth.tiff beside frame_<time>_rgb.tiff.
TEST(DepthFolders, PclImageGrabberLayoutWithTiffDepth) {
  telemesh::testing::ScratchDir tmp;
  const auto& d = tmp.path();
  const char* stamps[] = {"20121214T142255.814212", "20121214T142255.847545",
                          "20121214T142255.880878"};
  std::vector<Image<std::uint16_t>> depths;
  std::vector<ColorImage> colors;
  for (int i = 0; i < 3; ++i) {
    depths.push_back(RandomDepth(64, 48, 40 + static_cast<unsigned>(i), 8000));
    colors.push_back(RandomColor(64, 48, 50 + static_cast<unsigned>(i)));
    TiffWriteOptions o;
    o.compression = i == 0 ? TiffCompression::kNone : TiffCompression::kLzw;
    o.big_endian = i == 2;
    ASSERT_TRUE(WriteFileAtomic(d / fmt::format("frame_{}_depth.tiff", stamps[i]),
                                *EncodeTiff(depths.back().view(), o)));
    ASSERT_TRUE(WriteFileAtomic(d / fmt::format("frame_{}_rgb.tiff", stamps[i]),
                                *EncodeTiff(colors.back().view(), o)));
  }
  auto format = DetectSourceFormat(d);
  ASSERT_TRUE(format) << format.error().message;
  EXPECT_EQ(*format, "pcl-image-grabber");
  auto s = OpenSourceWithMeta(d);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "pcl-image-grabber");
  EXPECT_EQ(s->meta.frames, 3);
  EXPECT_TRUE(s->meta.has_color);
  EXPECT_FALSE(s->meta.timestamps_synthesized);
  const SensorCalibration& cal = s->source->rig().sensors.at(0);
  EXPECT_EQ(cal.depth_units_per_m, 1000.0f);
  const PinholeIntrinsics& k = cal.depth_camera.intrinsics;
  EXPECT_EQ(k.width, 64);
  EXPECT_EQ(k.height, 48);
  EXPECT_DOUBLE_EQ(k.fx, 52.5);  // 525 at 640 px, scaled to 64
  EXPECT_DOUBLE_EQ(k.fy, 52.5);
  EXPECT_DOUBLE_EQ(k.cx, 32.0);
  EXPECT_DOUBLE_EQ(k.cy, 24.0);
  FrameSet set;
  std::int64_t t0 = 0;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(*s->source->Next(set));
    if (i == 0) t0 = set.t_ns;
    EXPECT_EQ(set.frames[0].depth.raw, depths[static_cast<std::size_t>(i)]);
    EXPECT_EQ(set.frames[0].color, colors[static_cast<std::size_t>(i)]);
  }
  EXPECT_EQ(set.t_ns - t0, 66'666'000);  // .880878 - .814212 s
  // 2012-12-14 14:22:55 UTC
  EXPECT_EQ(t0, 1'355'494'975'814'212'000);
  // Caller's intrinsics replace PCL's defaults.
  SourceOptions opt;
  opt.intrinsics = PinholeIntrinsics{64, 48, 60, 61, 31.5, 23.5};
  auto s2 = OpenSourceWithMeta(d, opt);
  ASSERT_TRUE(s2) << s2.error().message;
  EXPECT_EQ(s2->source->rig().sensors[0].depth_camera.intrinsics.fy, 61.0);
}

TEST(DepthFolders, PclImageGrabberDepthOnlyAndMismatches) {
  telemesh::testing::ScratchDir tmp;
  const auto& d = tmp.path();
  const auto depth = RandomDepth(32, 24, 1, 5000);
  for (int i = 0; i < 4; ++i)
    ASSERT_TRUE(
        WriteFileAtomic(d / fmt::format("frame_{:04d}_depth.pgm", i), *EncodePgm(depth.view())));
  auto s = OpenSourceWithMeta(d);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "pcl-image-grabber");
  EXPECT_EQ(s->meta.frames, 4);
  EXPECT_FALSE(s->meta.has_color);
  EXPECT_TRUE(s->meta.timestamps_synthesized);  // "0001" is no time
  EXPECT_DOUBLE_EQ(s->source->rig().sensors[0].depth_camera.intrinsics.fx, 26.25);
  // Colour for only some frames, and not as many as depth: an error naming the lone depth file.
  ASSERT_TRUE(WriteColorImage(d / "frame_0000_rgb.png", RandomColor(32, 24, 2).view()));
  auto bad = OpenSourceWithMeta(d);
  ASSERT_FALSE(bad);
  EXPECT_THAT(bad.error().message, HasSubstr("frame_0001_depth.pgm"));
  // Timestamps on some frames only.
  telemesh::testing::ScratchDir tmp2;
  ASSERT_TRUE(WriteFileAtomic(tmp2.path() / "frame_20121214T142255.814212_depth.pgm",
                              *EncodePgm(depth.view())));
  ASSERT_TRUE(WriteFileAtomic(tmp2.path() / "frame_later_depth.pgm", *EncodePgm(depth.view())));
  auto mixed = OpenSourceWithMeta(tmp2.path());
  ASSERT_FALSE(mixed);
  EXPECT_THAT(mixed.error().message, HasSubstr("frame_later_depth.pgm"));
  EXPECT_THAT(mixed.error().message, HasSubstr("'later' is not a timestamp"));
}

// The rig folder's frames.csv may name TIFF and PGM depth as well as PNG.
TEST(DepthFolders, RigFolderReadsTiffAndPgmDepth) {
  telemesh::testing::ScratchDir tmp;
  const auto& d = tmp.path();
  Rig rig;
  SensorCalibration s;
  s.name = "cam0";
  s.depth_camera.intrinsics = {16, 12, 20, 20, 7.5, 5.5};
  s.color_camera = s.depth_camera;
  rig.sensors.push_back(s);
  ASSERT_TRUE(WriteFileAtomic(d / "rig.json", std::string_view(RigToJson(rig))));
  const auto a = RandomDepth(16, 12, 60), b = RandomDepth(16, 12, 61);
  TiffWriteOptions o;
  o.big_endian = true;
  ASSERT_TRUE(WriteFileAtomic(d / "cam0/depth/000000.tiff", *EncodeTiff(a.view(), o)));
  ASSERT_TRUE(WriteFileAtomic(d / "cam0/depth/000001.pgm", *EncodePgm(b.view())));
  ASSERT_TRUE(WriteFileAtomic(d / "frames.csv",
                              std::string_view("frame,sensor,t_capture_ns,depth,color,mask\n"
                                               "0,0,0,cam0/depth/000000.tiff,,\n"
                                               "1,0,33333333,cam0/depth/000001.pgm,,\n")));
  auto src = OpenSourceWithMeta(d);
  ASSERT_TRUE(src) << src.error().message;
  EXPECT_EQ(src->meta.format, "rig-folder");
  FrameSet set;
  ASSERT_TRUE(*src->source->Next(set));
  EXPECT_EQ(set.frames.at(0).depth.raw, a);
  ASSERT_TRUE(*src->source->Next(set));
  EXPECT_EQ(set.frames.at(0).depth.raw, b);
}

}  // namespace
}  // namespace telemesh::io
