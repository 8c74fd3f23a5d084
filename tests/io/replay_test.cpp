// Recording to a rig folder, replay at the recorded rate, and skipping bad frames.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>

#include <fmt/format.h>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/replay.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

void Write7Scenes(const fs::path& d, int n) {
  ASSERT_TRUE(
      WriteFileAtomic(d / "camera-intrinsics.txt", std::string_view("30 0 16\n0 30 12\n0 0 1\n")));
  for (int i = 0; i < n; ++i) {
    Image<std::uint16_t> depth(32, 24);
    for (std::size_t k = 0; k < depth.size(); ++k)
      depth.data()[k] = static_cast<std::uint16_t>(900 + k + static_cast<std::size_t>(i));
    ASSERT_TRUE(WriteDepthPng(d / fmt::format("frame-{:06d}.depth.png", i), depth.view()));
    ASSERT_TRUE(
        WriteColorImage(d / fmt::format("frame-{:06d}.color.png", i),
                        ColorImage(32, 24, Rgb8{9, 8, static_cast<std::uint8_t>(i)}).view()));
    ASSERT_TRUE(WriteFileAtomic(d / fmt::format("frame-{:06d}.pose.txt", i),
                                std::string_view("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")));
  }
}

TEST(Record, DatasetToRigFolderReplaysTheSameFrames) {
  telemesh::testing::ScratchDir src_dir, rec_dir;
  Write7Scenes(src_dir.path(), 3);
  auto src = OpenSource(src_dir.path());
  ASSERT_TRUE(src) << src.error().message;
  RigFolderWriteOptions opt;
  opt.color_extension = ".png";  // lossless, so the replay is exact
  auto stats = RecordToRigFolder(**src, rec_dir.path(), opt);
  ASSERT_TRUE(stats) << stats.error().message;
  EXPECT_EQ(stats->frame_sets, 3);
  auto a = OpenSource(src_dir.path());
  auto b = OpenSource(rec_dir.path());
  ASSERT_TRUE(a && b);
  FrameSet fa, fb;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(*(*a)->Next(fa));
    ASSERT_TRUE(*(*b)->Next(fb));
    EXPECT_EQ(fa.frames[0].depth.raw, fb.frames[0].depth.raw);
    EXPECT_EQ(fa.frames[0].color, fb.frames[0].color);
    EXPECT_EQ(fa.t_ns, fb.t_ns);
  }
  EXPECT_FALSE(*(*b)->Next(fb));
}

TEST(Replay, RealtimeKeepsTheRecordedRate) {
  telemesh::testing::ScratchDir dir;
  Write7Scenes(dir.path(), 4);  // 30 Hz: the last frame is 100 ms after the first
  for (double speed : {1.0, 4.0}) {
    auto src = OpenSource(dir.path());
    ASSERT_TRUE(src);
    ReplayOptions opt;
    opt.realtime = true;
    opt.speed = speed;
    ReplaySource replay(std::move(*src), opt);
    FrameSet set;
    const auto t0 = std::chrono::steady_clock::now();
    int n = 0;
    while (*replay.Next(set)) ++n;
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(n, 4);
    EXPECT_GE(ms, 100.0 / speed - 1.0);
    EXPECT_LT(ms, 100.0 / speed + 80.0);
  }
}

TEST(Replay, SkipBadReportsTheBadFrameAndCarriesOn) {
  telemesh::testing::ScratchDir dir;
  Write7Scenes(dir.path(), 3);
  auto bytes = ReadFileBytes(dir.path() / "frame-000001.depth.png");
  ASSERT_TRUE(bytes);
  bytes->resize(bytes->size() / 2);
  ASSERT_TRUE(WriteFileAtomic(dir.path() / "frame-000001.depth.png", *bytes));
  {
    auto src = OpenSource(dir.path());
    ASSERT_TRUE(src);
    ReplaySource strict(std::move(*src), {});
    FrameSet set;
    ASSERT_TRUE(*strict.Next(set));
    auto bad = strict.Next(set);
    ASSERT_FALSE(bad);
    EXPECT_THAT(bad.error().message, HasSubstr("frame-000001.depth.png"));
  }
  auto src = OpenSource(dir.path());
  ASSERT_TRUE(src);
  ReplayOptions opt;
  opt.skip_bad = true;
  ReplaySource replay(std::move(*src), opt);
  FrameSet set;
  std::vector<std::int64_t> got;
  while (true) {
    auto r = replay.Next(set);
    ASSERT_TRUE(r) << r.error().message;
    if (!*r) break;
    got.push_back(set.index);
  }
  EXPECT_EQ(got, (std::vector<std::int64_t>{0, 2}));
  ASSERT_EQ(replay.bad_frames().size(), 1u);
  EXPECT_EQ(replay.bad_frames()[0].position, 1);
  EXPECT_THAT(replay.bad_frames()[0].error.message, HasSubstr("frame-000001.depth.png"));
}

}  // namespace
}  // namespace telemesh::io
