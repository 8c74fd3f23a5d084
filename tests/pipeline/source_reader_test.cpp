// The live sender's read-ahead: sets arrive in order with their buffers reused, the end and errors
// of the source come through, and a slow source overlaps with a slow consumer.
#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "telemesh/pipeline/internal/source_reader.hpp"

namespace telemesh::pipeline {
namespace {

// A test double: `count` sets, each taking `work`, then the end (or an error, with fail_at).
class CountingSource final : public FrameSource {
 public:
  CountingSource(int count, std::chrono::milliseconds work, int fail_at = -1)
      : count_(count), work_(work), fail_at_(fail_at) {}
  const Rig& rig() const override { return rig_; }
  Expected<bool> Next(FrameSet& out) override {
    if (next_ == fail_at_) return Unexpected(ErrorCode::kIo, "camera unplugged");
    if (next_ >= count_) return false;
    std::this_thread::sleep_for(work_);
    out.index = next_++;
    out.frames.resize(1);
    return true;
  }
  std::string Describe() const override { return "counting"; }

 private:
  Rig rig_;
  int count_;
  std::chrono::milliseconds work_;
  int fail_at_;
  int next_ = 0;
};

TEST(SourceReader, DeliversEverySetInOrderThenTheEnd) {
  CountingSource source(20, std::chrono::milliseconds(0));
  internal::SourceReader reader(source);
  FrameSet set;
  double ms = -1;
  for (int i = 0; i < 20; ++i) {
    auto more = reader.Next(set, ms);
    ASSERT_TRUE(more && *more) << i;
    EXPECT_EQ(set.index, i);
    EXPECT_GE(ms, 0.0);
  }
  auto end = reader.Next(set, ms);
  ASSERT_TRUE(end);
  EXPECT_FALSE(*end);
}

TEST(SourceReader, PassesTheSourcesErrorOn) {
  CountingSource source(20, std::chrono::milliseconds(0), /*fail_at=*/3);
  internal::SourceReader reader(source);
  FrameSet set;
  double ms = 0;
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(reader.Next(set, ms));
  auto err = reader.Next(set, ms);
  ASSERT_FALSE(err);
  EXPECT_NE(err.error().message.find("camera unplugged"), std::string::npos);
}

TEST(SourceReader, OverlapsASlowSourceWithASlowConsumer) {
  // 10 sets of 30 ms work on each side: in turn 600 ms, overlapped about 330 ms.
  CountingSource source(10, std::chrono::milliseconds(30));
  internal::SourceReader reader(source);
  FrameSet set;
  double ms = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 10; ++i) {
    double waited = -1;
    ASSERT_TRUE(reader.Next(set, ms, &waited));
    EXPECT_GE(ms, 25.0);  // the source's own time, not the wait
    EXPECT_GE(waited, 0.0);
    EXPECT_LT(waited, 100.0);
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(s, 0.5) << "sets were not read ahead";
}

TEST(SourceReader, PacedReadsEachSetWhenItIsDueNotBefore) {
  // A fast source paced at 25 ms: set k is read at k periods, so it is fresh when taken.
  CountingSource source(6, std::chrono::milliseconds(0));
  const auto t0 = std::chrono::steady_clock::now();
  internal::SourceReader reader(source, std::chrono::milliseconds(25));
  FrameSet set;
  double ms = 0;
  for (int i = 0; i < 6; ++i) {
    double waited = -1;
    ASSERT_TRUE(reader.Next(set, ms, &waited));
    const double at_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_GE(at_ms, 25.0 * i - 1.0) << "set " << i << " came early";
    EXPECT_LT(waited, 15.0) << "set " << i << " was read long before it was taken";
  }
}

TEST(SourceReader, StopsWhileTheConsumerStillHoldsASet) {
  // Destroyed mid-stream (the sender reached its frame count): joins without reading on.
  CountingSource source(1000, std::chrono::milliseconds(1));
  {
    internal::SourceReader reader(source);
    FrameSet set;
    double ms = 0;
    ASSERT_TRUE(reader.Next(set, ms));
  }
  SUCCEED();
}

}  // namespace
}  // namespace telemesh::pipeline
