// The studio end to end: determinism (byte-identical for the same seed, any thread count), the
// writer's layout, the sim:// source.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/rig_folder.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/sim/sim_source.hpp"
#include "telemesh/sim/studio_writer.hpp"

namespace telemesh::sim {
namespace {

namespace fs = std::filesystem;

void WriteRun(const fs::path& dir, int threads, std::uint64_t seed) {
  const Parallel pool(threads);
  StudioConfig cfg;
  cfg.seed = seed;
  cfg.color = ColorMode::kRegistered;
  cfg.jitter_ms = 2.0;
  cfg.perturb_rot_deg = 0.3;
  cfg.perturb_trans_m = 0.005;
  auto studio = Studio::Create(cfg, pool);
  ASSERT_TRUE(studio) << studio.error().ToString();
  auto writer = StudioWriter::Create(dir, **studio);
  ASSERT_TRUE(writer) << writer.error().ToString();
  FrameSet set;
  StudioTruth truth;
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE((*studio)->Render(i, pool, set, &truth));
    ASSERT_TRUE(writer->Write(set, truth, **studio));
  }
  ASSERT_TRUE(writer->Close());
}

std::string Bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

TEST(Studio, SameSeedGivesByteIdenticalOutputForAnyThreadCount) {
  testing::ScratchDir a, b, c;
  WriteRun(a.path(), 1, 5);
  WriteRun(b.path(), 2, 5);
  WriteRun(c.path(), 2, 6);
  std::size_t files = 0, differ_from_other_seed = 0;
  for (const auto& e : fs::recursive_directory_iterator(a.path())) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), a.path());
    ASSERT_TRUE(fs::exists(b.path() / rel)) << rel;
    EXPECT_EQ(Bytes(e.path()), Bytes(b.path() / rel)) << rel;
    if (Bytes(e.path()) != Bytes(c.path() / rel)) ++differ_from_other_seed;
    ++files;
  }
  // rig.json, frames.csv, groundtruth.txt, gt/{rig.json,studio.json,poses.csv}, 2 cameras x 2
  // frames x (depth, colour, mask, gt depth, gt body index), 2 meshes.
  EXPECT_EQ(files, 6u + 2 * 2 * 5 + 2);
  EXPECT_GT(differ_from_other_seed, 10u);
}

TEST(Studio, FrameDoesNotDependOnWhatWasRenderedBefore) {
  // The renderers cache static visibility and shading between frames; a frame rendered cold must
  // equal the same frame rendered after others.
  const Parallel pool(2);
  StudioConfig cfg;
  cfg.profile = "kinect-v2";
  cfg.color = ColorMode::kNative;
  auto warm = Studio::Create(cfg, pool);
  auto cold = Studio::Create(cfg, pool);
  ASSERT_TRUE(warm && cold);
  FrameSet a, b;
  for (int i = 0; i < 4; ++i) ASSERT_TRUE((*warm)->Render(i, pool, a));
  ASSERT_TRUE((*cold)->Render(3, pool, b));
  for (std::size_t c = 0; c < a.frames.size(); ++c) {
    EXPECT_TRUE(a.frames[c].depth.raw == b.frames[c].depth.raw) << "camera " << c;
    EXPECT_TRUE(a.frames[c].color == b.frames[c].color) << "camera " << c;
    EXPECT_TRUE(a.frames[c].mask == b.frames[c].mask) << "camera " << c;
  }
}

TEST(Studio, ColourNoiseIsZeroMeanWithTheProfilesSigmaAndNewEveryFrame) {
  // The same instant rendered with and without sensor noise: the colour differences are the noise.
  const Parallel pool(2);
  StudioConfig cfg;
  cfg.profile = "kinect-v2";
  cfg.color = ColorMode::kNative;
  cfg.color_scale = 0.25;
  cfg.motion = Motion::kIdle;
  auto noisy = Studio::Create(cfg, pool);
  cfg.noise = false;
  auto clean = Studio::Create(cfg, pool);
  ASSERT_TRUE(noisy && clean);
  FrameSet a, b, c;
  ASSERT_TRUE((*noisy)->Render(0, pool, a));
  ASSERT_TRUE((*noisy)->Render(1, pool, c));
  ASSERT_TRUE((*clean)->Render(0, pool, b));
  double s = 0, s2 = 0, n = 0, same_next = 0;
  const ColorImage &x = a.frames[0].color, &y = b.frames[0].color, &z = c.frames[0].color;
  ASSERT_EQ(x.width(), y.width());
  for (int v = 0; v < x.height(); ++v) {
    for (int u = 0; u < x.width(); ++u) {
      const Rgb8 p = x(u, v), q = y(u, v);
      // Away from the clamps at 0 and 255, on every channel.
      if (q.r < 8 || q.r > 247 || q.g < 8 || q.g > 247 || q.b < 8 || q.b > 247) continue;
      const double d = static_cast<double>(p.g) - static_cast<double>(q.g);
      s += d;
      s2 += d * d;
      n += 1;
      if (z(u, v).g == p.g) same_next += 1;
    }
  }
  ASSERT_GT(n, 10000);
  const double sigma = 1.5;  // kinect-v2's color_noise_dn (sensor.cpp)
  EXPECT_NEAR(s / n, 0.0, 0.05);
  // The rounding to whole grey levels adds about 1/12 to the variance.
  EXPECT_NEAR(std::sqrt(s2 / n - (s / n) * (s / n)), std::sqrt(sigma * sigma + 1.0 / 12), 0.1);
  // The next frame draws new noise (a frozen pattern would repeat most values).
  EXPECT_LT(same_next / n, 0.5);
}

TEST(Studio, TwoPeopleGetTheirOwnBodyIndexAndCamerasTheirOwnClock) {
  const Parallel pool(2);
  StudioConfig cfg;
  cfg.people = 2;
  cfg.rig = "ring3";
  cfg.offset_ms = 5.0;
  cfg.color = ColorMode::kNone;
  auto studio = Studio::Create(cfg, pool);
  ASSERT_TRUE(studio) << studio.error().ToString();
  FrameSet set;
  StudioTruth truth;
  ASSERT_TRUE((*studio)->Render(3, pool, set, &truth));
  std::size_t seen[2] = {0, 0};
  for (const DepthView& v : truth.views)
    for (std::uint8_t l : v.labels.pixels())
      if (l < 2) ++seen[l];
  EXPECT_GT(seen[0], 1000u);
  EXPECT_GT(seen[1], 1000u);
  EXPECT_EQ(set.frames[0].t_capture_ns, 100000000);
  EXPECT_EQ(set.frames[2].t_capture_ns, 110000000);  // camera 2: 2 x 5 ms later
  EXPECT_FALSE(Studio::Create(StudioConfig{.people = 3}, pool));
}

TEST(Studio, WrittenFolderReadsBackWithBelievedAndTrueRigs) {
  testing::ScratchDir dir;
  WriteRun(dir.path(), 2, 1);
  auto source = io::RigFolderSource::Open(dir.path());
  ASSERT_TRUE(source) << source.error().ToString();
  EXPECT_EQ((*source)->size(), 2);
  FrameSet set;
  ASSERT_TRUE((*source)->Next(set));
  ASSERT_EQ(set.frames.size(), 2u);
  EXPECT_EQ(set.frames[0].depth.width(), 512);
  auto truth = io::ReadRigJson(dir.path() / "gt" / "rig.json");
  ASSERT_TRUE(truth);
  const double angle =
      RotationAngleRad((*source)->rig().sensors[0].T_rig_depth, truth->sensors[0].T_rig_depth);
  EXPECT_NEAR(angle * 180 / M_PI, 0.3, 1e-6);
  EXPECT_TRUE(fs::exists(dir.path() / "gt" / "mesh" / "000001_person0.ply"));
}

TEST(SimSource, UrlOpensALiveSourceThatReusesBuffers) {
  const Parallel pool(2);
  auto source = OpenSimSource(
      "sim://studio?rig=desk&profile=zed-mini&motion=talk&seed=3&frames=2&color=none", pool);
  ASSERT_TRUE(source) << source.error().ToString();
  EXPECT_EQ((*source)->rig().size(), 1u);
  EXPECT_EQ((*source)->size(), 2);
  FrameSet set;
  ASSERT_TRUE(*(*source)->Next(set));
  const std::uint16_t* buffer = set.frames[0].depth.raw.data();
  ASSERT_TRUE(*(*source)->Next(set));
  EXPECT_EQ(set.frames[0].depth.raw.data(), buffer);
  EXPECT_EQ(set.frames[0].t_capture_ns, 33333333);
  EXPECT_FALSE(*(*source)->Next(set));
  // The desk camera (a webcam on a monitor, 1.15 m away) sees the upper body: about 105K pixels.
  std::size_t person = 0;
  for (std::uint8_t m : set.frames[0].mask.pixels()) person += m == 1 ? 1 : 0;
  EXPECT_GT(person, 100000u);
}

TEST(SimSource, RoomUrlOpensAHandHeldScanWithTruePoses) {
  const Parallel pool(2);
  auto source = OpenSimSource("sim://room?profile=realsense-d435&seed=2&frames=2", pool);
  ASSERT_TRUE(source) << source.error().ToString();
  FrameSet set;
  ASSERT_TRUE(*(*source)->Next(set));
  ASSERT_TRUE(set.T_world_rig_gt.has_value());
  const Transform3d first = *set.T_world_rig_gt;
  ASSERT_TRUE(*(*source)->Next(set));
  EXPECT_GT(TranslationDistance(first, *set.T_world_rig_gt), 1e-4);
  EXPECT_EQ(set.frames[0].depth.units_per_m, 5000.0f);
  EXPECT_EQ(set.frames[0].color.width(), 848);
  EXPECT_FALSE(*(*source)->Next(set));
  EXPECT_FALSE(OpenSimSource("sim://room?rig=ring3", pool));
}

TEST(SimSource, BadUrlsNameWhatIsWrong) {
  const Parallel pool(1);
  auto a = ParseSimUrl("sim://studio?motion=dance");
  ASSERT_FALSE(a);
  EXPECT_NE(a.error().message.find("dance"), std::string::npos);
  auto b = ParseSimUrl("sim://studio?colour=native");
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().message.find("colour"), std::string::npos);
  EXPECT_FALSE(ParseSimUrl("file://x"));
  EXPECT_EQ(ParseSimUrl("sim://terrain").error().code, ErrorCode::kUnsupported);
  auto c = OpenSimSource("sim://studio?profile=kinect-v3", pool);
  ASSERT_FALSE(c);
  EXPECT_NE(c.error().message.find("kinect-v3"), std::string::npos);
}

}  // namespace
}  // namespace telemesh::sim
