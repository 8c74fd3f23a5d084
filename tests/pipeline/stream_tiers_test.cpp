// The tier controller: the cap, the uplink's queue and the viewers' wanted tier decide which (at
// most two) tiers a sender encodes.
#include "telemesh/pipeline/stream_tiers.hpp"

#include <gtest/gtest.h>

namespace telemesh::pipeline {
namespace {

TEST(StreamTiers, ParseNamesInLadderOrder) {
  auto t = ParseTiers("high,low");
  ASSERT_TRUE(t) << t.error().message;
  ASSERT_EQ(t->size(), 2u);
  EXPECT_EQ((*t)[0].name, "high");
  EXPECT_FLOAT_EQ((*t)[0].voxel_m, 0.005f);
  EXPECT_EQ((*t)[1].name, "low");
  EXPECT_EQ(ParseTiers("high,ultra").error().message,
            "tiers: 'ultra' is not high, medium, low or minimal");
  EXPECT_EQ(ParseTiers("low,high").error().message,
            "tiers: 'high' is out of order (best first: high, medium, low, minimal)");
  EXPECT_FALSE(ParseTiers(""));
}

TEST(TierController, HoldsTheCapWithLearntSizes) {
  TierControllerConfig cfg;
  cfg.max_kbps = 6000;  // 6 Mbit/s at 30 fps: 25 KB per frame
  TierController c(4, cfg);
  // Nothing learnt: the best tier, and the next one.
  EXPECT_EQ(c.Choose({}), (std::vector<std::uint32_t>{0, 1}));
  c.Observe(0, 90000);  // 21.6 Mbit/s
  c.Observe(1, 24000);  // 5.76 Mbit/s
  c.Observe(2, 5000);   // 1.2 Mbit/s: with tier 1, over the cap
  EXPECT_EQ(c.Choose({}), (std::vector<std::uint32_t>{1}));
  EXPECT_EQ(c.best(), 1u);
  TierController small(4, cfg);
  small.Observe(0, 90000);
  small.Observe(1, 24000);
  small.Observe(2, 800);  // 0.19 Mbit/s: both fit in 6 Mbit/s
  EXPECT_EQ(small.Choose({}), (std::vector<std::uint32_t>{1, 2}));
  // Without a cap the best tier comes back after a quiet while.
  TierControllerConfig free = cfg;
  free.max_kbps = 0;
  free.up_after_frames = 3;
  TierController d(4, free);
  d.Observe(0, 90000);
  d.Observe(1, 20000);
  EXPECT_EQ(d.Choose({}).front(), 0u);
}

TEST(TierController, AFullQueueStepsDownAndAQuietOneComesBack) {
  TierControllerConfig cfg;
  cfg.up_after_frames = 5;
  TierController c(3, cfg);
  c.Observe(0, 50000);
  c.Observe(1, 15000);
  c.Observe(2, 5000);
  TierFeedback congested;
  congested.queued_bytes = 1 << 20;
  EXPECT_EQ(c.Choose(congested).front(), 1u);
  EXPECT_EQ(c.Choose(congested).front(), 2u);
  EXPECT_EQ(c.Choose(congested), (std::vector<std::uint32_t>{2}));  // the last tier alone
  // A queue holding about one frame in flight is comfort too; more than half the limit is not.
  TierFeedback busy;
  busy.queued_bytes = cfg.max_queued_bytes / 2 + 1;
  for (int i = 0; i < 10; ++i) EXPECT_EQ(c.Choose(busy).front(), 2u);
  TierFeedback quiet;
  quiet.queued_bytes = 100000;
  std::uint32_t tier = 2;
  for (int i = 0; i < 5; ++i) tier = c.Choose(quiet).front();
  EXPECT_EQ(tier, 1u);
  for (int i = 0; i < 5; ++i) tier = c.Choose(quiet).front();
  EXPECT_EQ(tier, 0u);
}

TEST(TierController, ALinkThatCarriedATierTakesItAgainAfterCongestion) {
  TierControllerConfig cfg;
  cfg.up_after_frames = 5;
  TierController c(4, cfg);
  for (int i = 0; i < 3; ++i) {
    c.Observe(0, 700000, 50);
    c.Observe(1, 120000, 8);
    c.Observe(2, 25000, 17);  // slower than medium: a 5 mm mesh decimated
    c.Observe(3, 8000, 4);
  }
  TierFeedback fast;  // medium (28.8 Mbit/s) through a link that has shown 40 Mbit/s
  fast.uplink_kbps = 40000;
  fast.source_ms = 14;  // 16 ms left: medium alone
  EXPECT_EQ(c.Choose(fast), (std::vector<std::uint32_t>{1}));
  TierFeedback congested = fast;
  congested.queued_bytes = 1 << 20;
  EXPECT_EQ(c.Choose(congested).front(), 3u);  // one rung down, and past low, too slow
  // Quiet again, sending only minimal (2 Mbit/s measured): back past the slow low tier to medium,
  // which the link carried a moment ago.
  TierFeedback quiet;
  quiet.uplink_kbps = 2000;
  quiet.source_ms = 14;
  std::uint32_t tier = 3;
  for (int i = 0; i < 20 && tier != 1; ++i) tier = c.Choose(quiet).front();
  EXPECT_EQ(tier, 1u);
}

TEST(TierController, EncodesNothingBetterThanAnyViewerTakes) {
  TierController c(4, {});
  TierFeedback f;
  f.wanted_tier = 2;
  EXPECT_EQ(c.Choose(f), (std::vector<std::uint32_t>{2, 3}));
  f.wanted_tier = 9;  // out of range: the last tier
  EXPECT_EQ(c.Choose(f), (std::vector<std::uint32_t>{3}));
}

TEST(TierController, StepsDownUntilThePairFitsInAFrame) {
  TierControllerConfig cfg;  // 30 fps: the pair must fit in 0.9 x 33.3 = 30 ms
  TierController c(4, cfg);
  EXPECT_EQ(c.Choose({}).front(), 0u);
  // The first two frames of a tier are warm-up: a slow start does not count.
  c.Observe(1, 130000, 500);
  c.Observe(1, 130000, 500);
  for (int i = 0; i < 3; ++i) {
    c.Observe(0, 700000, 50);
    c.Observe(1, 130000, 14);
    c.Observe(2, 25000, 9);
    c.Observe(3, 20000, 4);
  }
  // high alone takes 50 ms; medium + low 23 ms.
  EXPECT_EQ(c.Choose({}), (std::vector<std::uint32_t>{1, 2}));
  // A source that takes 14 ms of the frame (a live simulator's render) leaves 16 ms: medium alone.
  TierFeedback rendering;
  rendering.source_ms = 14;
  EXPECT_EQ(c.Choose(rendering), (std::vector<std::uint32_t>{1}));
  // A best tier that fits alone is encoded alone when the pair does not fit.
  TierController e(4, cfg);
  for (int i = 0; i < 3; ++i) {
    e.Observe(0, 700000, 25);
    e.Observe(1, 130000, 14);
  }
  EXPECT_EQ(e.Choose({}), (std::vector<std::uint32_t>{0}));
  // A tier learnt slow in a bad moment is tried again after quiet whiles: its time is forgotten
  // bit by bit while it is not encoded.
  TierControllerConfig quick = cfg;
  quick.up_after_frames = 2;
  TierController f(2, quick);
  for (int i = 0; i < 3; ++i) {
    f.Observe(0, 1000, 45);
    f.Observe(1, 500, 5);
  }
  EXPECT_EQ(f.Choose({}).front(), 1u);
  std::uint32_t tier = 1;
  for (int i = 0; i < 20 && tier == 1; ++i) tier = f.Choose({}).front();
  EXPECT_EQ(tier, 0u);
  // A ladder not ordered by time: low (17 ms) is slower than medium. Pushed down to minimal
  // by a slow moment, the controller comes back past low to medium, which fits 16 ms alone.
  TierController g(4, quick);
  for (int i = 0; i < 3; ++i) {
    g.Observe(0, 700000, 50);
    g.Observe(1, 130000, 20);  // learnt in a slow moment
    g.Observe(2, 25000, 17);
    g.Observe(3, 20000, 4);
  }
  TierFeedback slow_source;
  slow_source.source_ms = 14;
  EXPECT_EQ(g.Choose(slow_source).front(), 3u);
  std::uint32_t g_tier = 3;
  for (int i = 0; i < 40 && g_tier != 1; ++i) g_tier = g.Choose(slow_source).front();
  EXPECT_EQ(g_tier, 1u);
  // Without the time limit the best tier stays.
  cfg.time_share = 0;
  TierController d(4, cfg);
  for (int i = 0; i < 3; ++i) {
    d.Observe(0, 700000, 50);
    d.Observe(1, 130000, 14);
  }
  EXPECT_EQ(d.Choose({}).front(), 0u);
}

}  // namespace
}  // namespace telemesh::pipeline
