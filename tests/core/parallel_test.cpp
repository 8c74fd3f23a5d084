#include "telemesh/core/parallel.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

namespace telemesh {
namespace {

TEST(Parallel, ForCoversTheRangeExactlyOnce) {
  for (int threads : {1, 2, 4}) {
    const Parallel pool(threads);
    EXPECT_EQ(pool.threads(), threads);
    std::vector<std::atomic<int>> hits(10007);
    pool.For(0, 10007, 64, [&](std::int64_t b, std::int64_t e) {
      for (std::int64_t i = b; i < e; ++i) hits[static_cast<std::size_t>(i)]++;
    });
    for (const auto& h : hits) ASSERT_EQ(h.load(), 1);
  }
}

TEST(Parallel, ReduceSumsExactly) {
  const Parallel pool(2);
  const std::int64_t n = 1000000;
  const std::int64_t sum = pool.Reduce(
      std::int64_t{0}, n, 1024, std::int64_t{0},
      [](std::int64_t b, std::int64_t e, std::int64_t acc) {
        for (std::int64_t i = b; i < e; ++i) acc += i;
        return acc;
      },
      [](std::int64_t a, std::int64_t b) { return a + b; });
  EXPECT_EQ(sum, n * (n - 1) / 2);
}

TEST(Parallel, UsesAtMostItsThreads) {
  const Parallel pool(2);
  std::mutex mu;
  std::set<std::thread::id> ids;
  pool.For(0, 256, 1, [&](std::int64_t, std::int64_t) {
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    std::lock_guard lock(mu);
    ids.insert(std::this_thread::get_id());
  });
  EXPECT_LE(ids.size(), 2u);
  EXPECT_GE(ids.size(), 1u);
  EXPECT_GE(HardwareThreads(), 1);
}

TEST(Parallel, EmptyRangeDoesNothing) {
  const Parallel pool(2);
  int calls = 0;
  pool.For(5, 5, 1, [&](std::int64_t, std::int64_t) { ++calls; });
  EXPECT_EQ(calls, 0);
  EXPECT_EQ(pool.Reduce(
                3, 1, 1, 42, [](std::int64_t, std::int64_t, int a) { return a + 1; },
                [](int a, int b) { return a + b; }),
            42);
}

}  // namespace
}  // namespace telemesh
