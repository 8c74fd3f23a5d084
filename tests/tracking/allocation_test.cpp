// A warm tracker reuses its buffers: counts the C++ heap allocations (operator new, replaced for
// this test program) that one Track call makes once the tracker has seen frames of this size.
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "telemesh/tracking/rgbd_tracker.hpp"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace telemesh::tracking {
namespace {

TEST(TrackerAllocations, WarmTrackerDoesNotAllocate) {
  // A tilted textured plane with a bump, frame moved by a few millimetres.
  const PinholeIntrinsics K{160, 120, 130.0, 130.0, 79.5, 59.5};
  DepthImageM depth_a(K.width, K.height), depth_b(K.width, K.height);
  ColorImage color(K.width, K.height);
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) {
      const double u = (x - K.cx) / K.fx, v = (y - K.cy) / K.fy;
      const double z = 1.2 + 0.3 * u + 0.1 * std::exp(-20 * (u * u + v * v));
      depth_a(x, y) = static_cast<float>(z);
      depth_b(x, y) = static_cast<float>(z + 0.003);
      const auto g = static_cast<std::uint8_t>(128 + 100 * std::sin(9 * u) * std::cos(7 * v));
      color(x, y) = {g, g, g};
    }
  const Parallel pool(2);
  ModelView model;
  ModelViewFromFrame(depth_a.view(), color.view(), K, Transform3d{}, pool, model);
  RgbdTracker tracker(TrackingConfig{}, pool);
  TrackingInput in;
  in.depth_m = depth_b.view();
  in.color = color.view();
  in.intrinsics = K;
  in.gyro = GyroPrior{Eigen::Matrix3d::Identity(), 100.0};
  const long cold = g_allocations.load();
  ASSERT_TRUE(tracker.Track(in, model, Transform3d{}).ok);
  EXPECT_GT(g_allocations.load() - cold, 0);  // the first call sizes the pyramids: counted
  ASSERT_TRUE(tracker.Track(in, model, Transform3d{}).ok);
  const long before = g_allocations.load();
  const TrackResult r = tracker.Track(in, model, Transform3d{});
  const long during = g_allocations.load() - before;
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_EQ(during, 0);
  // Rebuilding the model view into the same object does not allocate either.
  const long before_mv = g_allocations.load();
  ModelViewFromFrame(depth_b.view(), color.view(), K, r.T_world_cam, pool, model);
  EXPECT_EQ(g_allocations.load() - before_mv, 0);
}

}  // namespace
}  // namespace telemesh::tracking
