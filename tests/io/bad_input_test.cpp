// Bad input, one case per failure the issue lists: each gives an error that names the file and the
// problem, with no crash and no huge allocation; `telemesh info` exits non-zero on it.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstring>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "support/test_data.hpp"
#include "telemesh/io/datasets.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/io/trajectory.hpp"

namespace telemesh::io {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::span<const std::uint8_t> Bytes(const std::string& s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

// A 7-Scenes folder of `n` 32 x 24 frames written by our own writers.
void Write7Scenes(const fs::path& d, int n) {
  ASSERT_TRUE(
      WriteFileAtomic(d / "camera-intrinsics.txt", std::string_view("30 0 16\n0 30 12\n0 0 1\n")));
  for (int i = 0; i < n; ++i) {
    Image<std::uint16_t> depth(32, 24, static_cast<std::uint16_t>(1000 + i));
    ASSERT_TRUE(WriteDepthPng(d / fmt::format("frame-{:06d}.depth.png", i), depth.view()));
    ASSERT_TRUE(WriteColorImage(d / fmt::format("frame-{:06d}.color.jpg", i),
                                ColorImage(32, 24, Rgb8{9, 9, 9}).view()));
    ASSERT_TRUE(WriteFileAtomic(
        d / fmt::format("frame-{:06d}.pose.txt", i),
        std::string_view(fmt::format("1 0 0 {}\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", i * 0.01))));
  }
}

std::string OpenError(const fs::path& p) {
  auto s = OpenSource(p);
  if (s) return "";
  return s.error().message;
}

// Opens and reads every frame; the first error's message, or "" when all frames read.
std::string ReadAllError(const fs::path& p) {
  auto s = OpenSource(p);
  if (!s) return s.error().message;
  FrameSet set;
  while (true) {
    auto more = (*s)->Next(set);
    if (!more) return more.error().message;
    if (!*more) return "";
  }
}

TEST(BadInput, TruncatedPngNamesTheFile) {
  telemesh::testing::ScratchDir tmp;
  auto png = EncodePng(Image<std::uint16_t>(64, 48, 1234).view());
  ASSERT_TRUE(png);
  png->resize(png->size() / 2);
  const fs::path p = tmp.path() / "cut.png";
  ASSERT_TRUE(WriteFileAtomic(p, *png));
  auto r = ReadDepthPng(p);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("cut.png"));
  EXPECT_THAT(r.error().message, HasSubstr("PNG"));
}

// A PNG whose header claims 10^9 x 10^9 pixels (valid CRC): refused before any allocation.
TEST(BadInput, AbsurdPngSizeIsRefused) {
  auto crc32 = [](const std::uint8_t* d, std::size_t n) {
    std::uint32_t c = 0xFFFFFFFFu;
    for (std::size_t i = 0; i < n; ++i) {
      c ^= d[i];
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
  };
  std::vector<std::uint8_t> b = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n',
                                 0,    0,   0,   13,  'I',  'H',  'D',  'R'};
  const std::uint32_t dim = 1'000'000'000;
  for (int rep = 0; rep < 2; ++rep)
    for (int s = 24; s >= 0; s -= 8) b.push_back(static_cast<std::uint8_t>(dim >> s));
  b.insert(b.end(), {16, 0, 0, 0, 0});  // 16-bit gray
  const std::uint32_t c = crc32(b.data() + 12, 17);
  for (int s = 24; s >= 0; s -= 8) b.push_back(static_cast<std::uint8_t>(c >> s));
  auto r = DecodePngGray16(b);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("PNG"));
}

TEST(BadInput, CorruptJpegNamesTheFile) {
  telemesh::testing::ScratchDir tmp;
  auto jpg = EncodeJpeg(ColorImage(64, 48, Rgb8{1, 2, 3}).view());
  ASSERT_TRUE(jpg);
  for (std::size_t i = 20; i < jpg->size(); ++i) (*jpg)[i] = static_cast<std::uint8_t>(i * 7);
  const fs::path p = tmp.path() / "bad.jpg";
  ASSERT_TRUE(WriteFileAtomic(p, *jpg));
  auto r = ReadColorImage(p);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("bad.jpg"));
  EXPECT_THAT(r.error().message, HasSubstr("JPEG"));
}

TEST(BadInput, TruncatedPlyAndAbsurdCounts) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.triangles = {{0, 1, 2}};
  auto bytes = EncodePly(m);
  ASSERT_TRUE(bytes);
  bytes->resize(bytes->size() - 5);
  auto r = DecodePly(*bytes);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("truncated"));

  const std::string huge =
      "ply\nformat binary_little_endian 1.0\nelement vertex 200000000\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n\x01\x02";
  auto h = DecodePly(Bytes(huge));
  ASSERT_FALSE(h);
  EXPECT_THAT(h.error().message, HasSubstr("200000000"));
  const std::string absurd =
      "ply\nformat ascii 1.0\nelement vertex 1000000000000000000\nproperty float x\nend_header\n";
  auto a = DecodePly(Bytes(absurd));
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, ErrorCode::kOutOfRange);
  const std::string bad_index =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n3 0 0 7\n";
  auto bi = DecodePly(Bytes(bad_index));
  ASSERT_FALSE(bi);
  EXPECT_THAT(bi.error().message, HasSubstr("vertex index 7"));
  // fuzz_ply found this: a second vertex element with a partial normal overflowed the first one's
  // arrays.
  const std::string two =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
      "property float z\nproperty float nx\nproperty float ny\nproperty float nz\n"
      "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\n"
      "end_header\n0 0 0 0 0 1\n1 1 1 1\n2 2 2 2\n3 3 3 3\n";
  auto tv = DecodePly(Bytes(two));
  ASSERT_FALSE(tv);
  EXPECT_THAT(tv.error().message, HasSubstr("more than one vertex element"));
}

TEST(BadInput, PcdTruncatedCorruptAndAbsurd) {
  PcdCloud p = ToPcd(PointCloud{{{1, 2, 3}, {4, 5, 6}}, {}, {}, {}});
  auto bin = EncodePcd(p, PcdEncoding::kBinary);
  ASSERT_TRUE(bin);
  bin->resize(bin->size() - 3);
  auto t = DecodePcd(*bin);
  ASSERT_FALSE(t);
  EXPECT_THAT(t.error().message, HasSubstr("truncated"));

  auto lzf = EncodePcd(p, PcdEncoding::kBinaryCompressed);
  ASSERT_TRUE(lzf);
  (*lzf)[lzf->size() - 4] = 0xE0;  // a back-reference before the start of the output
  (*lzf)[lzf->size() - 3] = 0xFF;
  auto c = DecodePcd(*lzf);
  ASSERT_FALSE(c);
  EXPECT_THAT(c.error().message, HasSubstr("binary_compressed"));

  const std::string absurd =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1000000000\nHEIGHT "
      "1000000000\n"
      "POINTS 1000000000000000000\nDATA binary\n";
  auto a = DecodePcd(Bytes(absurd));
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, ErrorCode::kOutOfRange);
  EXPECT_THAT(a.error().message, HasSubstr("WIDTH"));
  // A plausible header over too little data: refused before allocating 2^28 points.
  const std::string big =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 268435456\nHEIGHT 1\nPOINTS "
      "268435456\n"
      "DATA binary_compressed\n\x10\x00\x00\x00\x00\x00\x00\xC0";
  auto b = DecodePcd(Bytes(big));
  ASSERT_FALSE(b);
  EXPECT_THAT(b.error().message, HasSubstr("binary_compressed"));
}

TEST(BadInput, CorruptOrTruncatedXmlNamesTheFile) {
  const std::string ok =
      "<?xml version=\"1.0\"?>\n<opencv_storage>\n<intrinsic "
      "type_id=\"opencv-matrix\"><rows>3</rows>"
      "<cols>3</cols><dt>f</dt><data>525. 0. 320. 0. 525. 240. 0. 0. 1.</data></intrinsic>\n"
      "</opencv_storage>\n";
  ASSERT_TRUE(ParseOpenCvCameraXml(ok, "a_camera.xml"));
  auto t = ParseOpenCvCameraXml(ok.substr(0, ok.size() / 2), "a_camera.xml");
  ASSERT_FALSE(t);
  EXPECT_THAT(t.error().message, HasSubstr("a_camera.xml"));
  std::string bad = ok;
  bad.replace(bad.find("525. 0. 320."), 4, "5x5.");
  auto b = ParseOpenCvCameraXml(bad, "b_camera.xml");
  ASSERT_FALSE(b);
  EXPECT_THAT(b.error().message, HasSubstr("b_camera.xml"));
  EXPECT_THAT(b.error().message, HasSubstr("5x5."));
}

TEST(BadInput, MissingFrameFileAndGap) {
  telemesh::testing::ScratchDir tmp;
  Write7Scenes(tmp.path(), 4);
  ASSERT_EQ(OpenError(tmp.path()), "");
  fs::remove(tmp.path() / "frame-000001.depth.png");
  EXPECT_THAT(OpenError(tmp.path()), HasSubstr("frame-000001.depth.png: missing"));
  for (const char* k : {"color.jpg", "pose.txt"})
    fs::remove(tmp.path() / fmt::format("frame-000001.{}", k));
  EXPECT_THAT(OpenError(tmp.path()), HasSubstr("frame-000001 is missing"));
}

TEST(BadInput, CorruptPoseNamesTheFile) {
  telemesh::testing::ScratchDir tmp;
  Write7Scenes(tmp.path(), 2);
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "frame-000001.pose.txt",
                              std::string_view("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")));
  const std::string e = OpenError(tmp.path());
  EXPECT_THAT(e, HasSubstr("frame-000001.pose.txt"));
}

TEST(BadInput, MismatchedSizesNameTheFile) {
  telemesh::testing::ScratchDir tmp;
  Write7Scenes(tmp.path(), 3);
  ASSERT_TRUE(
      WriteDepthPng(tmp.path() / "frame-000002.depth.png", Image<std::uint16_t>(16, 12, 1).view()));
  const std::string e = ReadAllError(tmp.path());
  EXPECT_THAT(e,
              HasSubstr("frame-000002.depth.png: depth is 16 x 12, but the sequence is 32 x 24"));
  Write7Scenes(tmp.path(), 3);
  ASSERT_TRUE(WriteColorImage(tmp.path() / "frame-000001.color.jpg", ColorImage(16, 12).view()));
  EXPECT_THAT(ReadAllError(tmp.path()), HasSubstr("frame-000001.color.jpg: colour is 16 x 12"));
}

TEST(BadInput, TimestampsGoingBackwards) {
  telemesh::testing::ScratchDir tmp;
  ASSERT_TRUE(
      WriteFileAtomic(tmp.path() / "rgb.txt", std::string_view("1.0 rgb/a.png\n2.0 rgb/b.png\n")));
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "depth.txt",
                              std::string_view("# depth\n1.0 depth/a.png\n0.5 depth/b.png\n")));
  const std::string e = OpenError(tmp.path());
  EXPECT_THAT(e, HasSubstr("depth.txt:3"));
  EXPECT_THAT(e, HasSubstr("goes backwards"));
  auto traj = ParseTumTrajectory("2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "groundtruth.txt");
  ASSERT_FALSE(traj);
  EXPECT_THAT(traj.error().message, HasSubstr("groundtruth.txt:2"));
}

// The program itself: built beside the Release tests (the sanitizer build has no apps).
#ifdef TELEMESH_CLI
struct RunResult {
  int exit_code = -1;
  std::string output;
};

// Runs the built `telemesh` with arguments (stderr folded into the output).
RunResult RunCli(const std::string& args, bool with_stderr = true) {
  RunResult r;
  const std::string cmd =
      fmt::format("'{}' {} {}", TELEMESH_CLI, args, with_stderr ? "2>&1" : "2>/dev/null");
  std::FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TEST(BadInput, InfoExitsNonZeroNamingTheFile) {
  telemesh::testing::ScratchDir tmp;
  const fs::path p = tmp.path() / "cut.pcd";
  ASSERT_TRUE(WriteFileAtomic(p, std::string_view("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F "
                                                  "F\nWIDTH 5\nPOINTS 5\nDATA binary\n123")));
  const RunResult r = RunCli("info " + p.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("cut.pcd"));
  EXPECT_THAT(r.output, HasSubstr("truncated"));
  const RunResult missing = RunCli("info " + (tmp.path() / "nothing-here").string());
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.output, HasSubstr("nothing-here"));
}

TEST(BadInput, InfoVerifyFailsOnABadFrameAndSkipBadCarriesOn) {
  telemesh::testing::ScratchDir tmp;
  Write7Scenes(tmp.path(), 4);
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "frame-000002.depth.png",
                              std::string_view("\x89PNG\r\n\x1a\n garbage")));
  const RunResult strict = RunCli("info --verify --depth-frames 0 " + tmp.path().string());
  EXPECT_EQ(strict.exit_code, 1);
  EXPECT_THAT(strict.output, HasSubstr("frame-000002.depth.png"));
  const RunResult skip = RunCli("info --json --verify --skip-bad " + tmp.path().string(), false);
  ASSERT_EQ(skip.exit_code, 0) << skip.output;
  const auto j = nlohmann::json::parse(skip.output, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << skip.output;
  EXPECT_EQ(j["verify"]["frame_sets_read"], 3);
  ASSERT_EQ(j["verify"]["bad_frames"].size(), 1u);
  EXPECT_EQ(j["verify"]["bad_frames"][0]["position"], 2);
  EXPECT_THAT(j["verify"]["bad_frames"][0]["error"].get<std::string>(),
              HasSubstr("frame-000002.depth.png"));
}

TEST(Info, JsonOnAGoodFolderHasTheKeys) {
  telemesh::testing::ScratchDir tmp;
  Write7Scenes(tmp.path(), 3);
  const RunResult r = RunCli("info --json " + tmp.path().string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.output;
  EXPECT_EQ(j["format"], "7scenes");
  EXPECT_EQ(j["frames"], 3);
  EXPECT_EQ(j["has_ground_truth"], true);
  EXPECT_EQ(j["sensors"].size(), 1u);
  EXPECT_EQ(j["intrinsics"]["fx"], 30.0);
  EXPECT_EQ(j["depth_scale"], 1000.0);
  EXPECT_NEAR(j["depth_range"]["min_m"].get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(j["depth_range"]["max_m"].get<double>(), 1.002, 1e-9);
}

#endif  // TELEMESH_CLI

}  // namespace
}  // namespace telemesh::io
