// Background removal and people labelling, on synthetic images and on the simulated studio against
// its ground-truth person masks.
#include "telemesh/preprocess/segmentation.hpp"

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "telemesh/sim/studio.hpp"

namespace telemesh::preprocess {
namespace {

PinholeIntrinsics Kinect() { return PinholeIntrinsics::FromFov(512, 424, 70.6, 60.0); }

// Intersection over union of "body index is a person" against "ground-truth mask > 0".
double Iou(const BodyIndexImage& body, const MaskImage& truth) {
  std::int64_t inter = 0, uni = 0;
  for (std::size_t i = 0; i < body.size(); ++i) {
    const bool a = body.data()[i] != kBodyIndexNone, b = truth.data()[i] != 0;
    inter += a && b;
    uni += a || b;
  }
  return uni ? static_cast<double>(inter) / static_cast<double>(uni) : 1.0;
}

TEST(FloorPlane, RecoversATiltedPlane) {
  const PinholeIntrinsics k = Kinect();
  // Floor 1.1 m below a camera pitched down by 20 degrees (camera y points down).
  const float pitch = 20.0f * std::numbers::pi_v<float> / 180.0f;
  const Eigen::Vector3f up(0, -std::cos(pitch), -std::sin(pitch));  // world up in camera frame
  DepthImage depth;
  depth.raw = Image<std::uint16_t>(k.width, k.height, 0);
  for (int y = 0; y < k.height; ++y) {
    for (int x = 0; x < k.width; ++x) {
      const Eigen::Vector3f ray(static_cast<float>((x - k.cx) / k.fx),
                                static_cast<float>((y - k.cy) / k.fy), 1.0f);
      const float t = -1.1f / ray.dot(up);  // up . p = -1.1
      if (t > 0 && t < 6) depth.raw(x, y) = static_cast<std::uint16_t>(std::lround(t * 1000));
    }
  }
  auto plane = FitFloorPlane(depth, k, {}, {.up_in_camera = up});
  ASSERT_TRUE(plane.has_value()) << plane.error().message;
  EXPECT_GT(plane->normal.dot(up), std::cos(0.5 * std::numbers::pi / 180));
  EXPECT_NEAR(plane->d, 1.1f, 0.005f);
  MaskImage mask;
  const std::int64_t removed = RemovePlane(depth, k, *plane, 0.02f, mask);
  std::int64_t valid = 0;
  for (std::uint16_t d : depth.raw.pixels()) valid += d != 0;
  EXPECT_EQ(removed, valid);
  // A wall-only image has no plane within the tilt limit.
  DepthImage wall;
  wall.raw = Image<std::uint16_t>(k.width, k.height, 2000);
  EXPECT_FALSE(FitFloorPlane(wall, k, {}, {.up_in_camera = up}).has_value());
}

TEST(LabelPeople, RanksComponentsBySizeAndDropsSpecks) {
  DepthImage depth;
  depth.raw = Image<std::uint16_t>(100, 50, 0);
  MaskImage mask(100, 50, 1);
  for (int y = 5; y < 45; ++y)
    for (int x = 5; x < 30; ++x) depth.raw(x, y) = 1500;  // 1000 px
  for (int y = 5; y < 45; ++y)
    for (int x = 40; x < 80; ++x) depth.raw(x, y) = 2000;  // 1600 px: the larger one
  for (int y = 5; y < 45; ++y)
    for (int x = 60; x < 80; ++x) depth.raw(x, y) = 2400;  // a depth step cuts it: 800 + 800
  for (int y = 0; y < 3; ++y)
    for (int x = 90; x < 93; ++x) depth.raw(x, y) = 1000;  // a 9 px speck
  BodyIndexImage body;
  ComponentScratch scratch;
  EXPECT_EQ(LabelPeople(depth, mask, {.min_pixels = 100}, body, scratch), 3);
  EXPECT_EQ(body(10, 10), 0);  // 1000 px
  EXPECT_EQ(body(45, 10), 1);  // 800 px, first found of the two halves
  EXPECT_EQ(body(70, 10), 2);
  EXPECT_EQ(body(91, 1), kBodyIndexNone);
  EXPECT_EQ(body(0, 0), kBodyIndexNone);
  EXPECT_EQ(LabelPeople(depth, mask, {.min_pixels = 100, .max_people = 1}, body, scratch), 1);
  EXPECT_EQ(body(45, 10), kBodyIndexNone);
  MaskImage out;
  BodyIndexToMask(body, out);
  EXPECT_EQ(out(10, 10), 1);
  EXPECT_EQ(out(45, 10), 0);
}

TEST(BackgroundModel, LearnsMeanAndSigmaAndRefusesOtherSizes) {
  BackgroundModel model;
  DepthImage a, b;
  a.raw = Image<std::uint16_t>(4, 4, 2000);
  b.raw = Image<std::uint16_t>(4, 4, 2010);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(model.Learn(a).has_value());
    ASSERT_TRUE(model.Learn(b).has_value());
  }
  const auto [mean, sigma] = model.At(1, 1);
  EXPECT_NEAR(mean, 2.005f, 1e-4f);
  EXPECT_NEAR(sigma, 0.00527f, 1e-4f);  // sample sigma of five 2000s and five 2010s
  DepthImage frame;
  frame.raw = Image<std::uint16_t>(4, 4, 2000);
  frame.raw(0, 0) = 1900;  // 10 cm in front: foreground
  frame.raw(1, 0) = 1980;  // within k sigma + margin: background
  MaskImage mask;
  auto fg = model.Apply(frame, mask);
  ASSERT_TRUE(fg.has_value());
  EXPECT_EQ(*fg, 1);
  EXPECT_EQ(mask(0, 0), 1);
  DepthImage other;
  other.raw = Image<std::uint16_t>(8, 4, 2000);
  const Status s = model.Learn(other);
  ASSERT_FALSE(s.has_value());
  EXPECT_NE(s.error().message.find("is 8x4 but the model is 4x4"), std::string::npos);
}

class StudioSegmentation : public ::testing::Test {
 protected:
  void SetUp() override {
    sim::StudioConfig c;
    c.distortion = false;  // pinhole depth: the tests need no undistortion
    c.motion = sim::Motion::kWave;
    auto studio = sim::Studio::Create(c, pool_);
    ASSERT_TRUE(studio.has_value()) << studio.error().message;
    studio_ = std::move(*studio);
  }
  // World up (+z in the studio) in camera `i`'s frame.
  Eigen::Vector3f Up(std::size_t i) const {
    const Eigen::Matrix3d& R = studio_->rig().sensors[i].T_rig_depth.R;
    return (R.transpose() * Eigen::Vector3d::UnitZ()).cast<float>();
  }
  Parallel pool_{2};
  std::unique_ptr<sim::Studio> studio_;
};

TEST_F(StudioSegmentation, ThresholdFloorAndComponentsFindThePerson) {
  FrameSet set;
  ASSERT_TRUE(studio_->Render(12, pool_, set).has_value());
  for (std::size_t i = 0; i < set.frames.size(); ++i) {
    const RGBDFrame& f = set.frames[i];
    const PinholeIntrinsics& k = studio_->rig().sensors[i].depth_camera.intrinsics;
    MaskImage mask;
    ThresholdMask(f.depth, 2.8f, mask);  // seed 002's z_max: the person stands 2.1 m away
    auto floor = FitFloorPlane(f.depth, k, mask, {.up_in_camera = Up(i)});
    ASSERT_TRUE(floor.has_value()) << floor.error().message;
    RemovePlane(f.depth, k, *floor, 0.03f, mask);
    BodyIndexImage body;
    ComponentScratch scratch;
    EXPECT_EQ(LabelPeople(f.depth, mask, {}, body, scratch), 1) << "camera " << i;
    const double iou = Iou(body, f.mask);
    EXPECT_GT(iou, 0.9) << "camera " << i;
  }
}

TEST_F(StudioSegmentation, LearnedBackgroundAndFloorFindThePerson) {
  // Learn the room from ten frames. The simulator has no empty studio, so each learning frame
  // drops the pixels where the person is (as if they had stepped out there): what remains is the
  // room's own noisy depth.
  std::vector<BackgroundModel> models(studio_->rig().size());
  FrameSet set;
  for (int n = 0; n < 10; ++n) {
    ASSERT_TRUE(studio_->Render(n * 9, pool_, set).has_value());
    for (std::size_t i = 0; i < set.frames.size(); ++i) {
      DepthImage room = set.frames[i].depth;
      for (std::size_t p = 0; p < room.raw.size(); ++p) {
        if (set.frames[i].mask.data()[p] != 0) room.raw.data()[p] = 0;
      }
      ASSERT_TRUE(models[i].Learn(room).has_value());
    }
  }
  ASSERT_TRUE(studio_->Render(100, pool_, set).has_value());
  for (std::size_t i = 0; i < set.frames.size(); ++i) {
    const RGBDFrame& f = set.frames[i];
    const PinholeIntrinsics& k = studio_->rig().sensors[i].depth_camera.intrinsics;
    MaskImage mask;
    ASSERT_TRUE(models[i].Apply(f.depth, mask).has_value());
    // Floor the person hid in every learning frame has no background: the floor plane takes it.
    auto floor = FitFloorPlane(f.depth, k, {}, {.up_in_camera = Up(i)});
    ASSERT_TRUE(floor.has_value()) << floor.error().message;
    RemovePlane(f.depth, k, *floor, 0.03f, mask);
    BodyIndexImage body;
    ComponentScratch scratch;
    EXPECT_EQ(LabelPeople(f.depth, mask, {}, body, scratch), 1) << "camera " << i;
    EXPECT_GT(Iou(body, f.mask), 0.9) << "camera " << i;
  }
}

}  // namespace
}  // namespace telemesh::preprocess
