// The RGB-D tracker on an analytic room (ray-cast walls, a ball and a box, a smooth texture):
// recovery of a known motion, the gyro prior on a plane, loss on a view that does not overlap,
// relocalisation against keyframes after a jump, and errors on bad input.
#include "telemesh/tracking/rgbd_tracker.hpp"

#include <cmath>
#include <limits>
#include <numbers>

#include <gtest/gtest.h>

namespace telemesh::tracking {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

PinholeIntrinsics Camera() { return {640, 480, 525.0, 525.0, 319.5, 239.5}; }

// A camera at `eye` looking along world direction yaw (about +z, 0 = +x) and pitch, z up.
Transform3d LookPose(const Eigen::Vector3d& eye, double yaw_deg, double pitch_deg = 0) {
  const Eigen::Matrix3d R_world_look =
      (Eigen::AngleAxisd(yaw_deg * kDeg, Eigen::Vector3d::UnitZ()) *
       Eigen::AngleAxisd(-pitch_deg * kDeg, Eigen::Vector3d::UnitY()))
          .toRotationMatrix();
  Eigen::Matrix3d R_look_cam;  // camera z forward (+x), x right (-y), y down (-z)
  R_look_cam.col(0) = Eigen::Vector3d(0, -1, 0);
  R_look_cam.col(1) = Eigen::Vector3d(0, 0, -1);
  R_look_cam.col(2) = Eigen::Vector3d(1, 0, 0);
  return Transform3d::FromRt(R_world_look * R_look_cam, eye);
}

struct Scene {
  bool room = true;  // else a single wall at x = 2
  double Cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
    double best = std::numeric_limits<double>::infinity();
    if (!room) {
      if (d.x() > 1e-9) best = (2.0 - o.x()) / d.x();
      return best;
    }
    // Inside of the room [-2, 2] x [-1.5, 1.5] x [-1.2, 1.3].
    const Eigen::Vector3d lo(-2, -1.5, -1.2), hi(2, 1.5, 1.3);
    for (int a = 0; a < 3; ++a) {
      if (std::abs(d[a]) < 1e-12) continue;
      const double t = ((d[a] > 0 ? hi[a] : lo[a]) - o[a]) / d[a];
      if (t > 0) best = std::min(best, t);
    }
    // A ball.
    const Eigen::Vector3d c(1.3, 0.35, 0.1);
    const double r = 0.35;
    const Eigen::Vector3d oc = o - c;
    const double b = oc.dot(d), cc = oc.squaredNorm() - r * r, a2 = d.squaredNorm();
    const double disc = b * b - a2 * cc;
    if (disc > 0) {
      const double t = (-b - std::sqrt(disc)) / a2;
      if (t > 0) best = std::min(best, t);
    }
    // A box (slabs).
    const Eigen::Vector3d blo(0.9, -0.9, -1.2), bhi(1.5, -0.3, -0.5);
    double t0 = 0, t1 = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
      const double inv = 1.0 / d[a];
      double ta = (blo[a] - o[a]) * inv, tb = (bhi[a] - o[a]) * inv;
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
    }
    if (t0 < t1 && t0 > 0) best = std::min(best, t0);
    return best;
  }
  static double Texture(const Eigen::Vector3d& p) {
    return 0.5 + 0.2 * std::sin(5.0 * p.x() + 1.0) * std::sin(4.0 * p.y()) +
           0.2 * std::sin(6.0 * p.z() + 3.0 * p.y() + 0.5 * p.x());
  }
};

struct Rendered {
  DepthImageM depth;
  ColorImage color;
};

Rendered Render(const Scene& scene, const Transform3d& T_world_cam, bool color = true) {
  const PinholeIntrinsics k = Camera();
  Rendered out{DepthImageM(k.width, k.height, 0.0f), {}};
  if (color) out.color = ColorImage(k.width, k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const Eigen::Vector3d dc((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
      const double t = scene.Cast(T_world_cam.t, T_world_cam.R * dc);
      if (!std::isfinite(t) || t > 8) continue;
      out.depth(x, y) = static_cast<float>(t);  // dc has z = 1: t is the depth
      if (color) {
        const double i =
            std::clamp(Scene::Texture(T_world_cam.t + t * (T_world_cam.R * dc)), 0.0, 1.0);
        const auto v = static_cast<std::uint8_t>(std::lround(i * 255.0));
        out.color(x, y) = {v, v, v};
      }
    }
  return out;
}

TrackingInput Input(const Rendered& r) {
  TrackingInput in;
  in.depth_m = r.depth.view();
  in.color = r.color.view();
  in.intrinsics = Camera();
  return in;
}

double TransErr(const Transform3d& a, const Transform3d& b) { return TranslationDistance(a, b); }
double RotErrDeg(const Transform3d& a, const Transform3d& b) {
  return RotationAngleRad(a, b) / kDeg;
}

class TrackerTest : public ::testing::Test {
 protected:
  Parallel pool{2};
  Scene room;
};

TEST_F(TrackerTest, RecoversKnownMotionOfRoom) {
  const Transform3d T_a = LookPose({-0.3, 0.1, 0.2}, 5, -10);
  const Transform3d delta = Transform3d::FromAxisAngle(Eigen::Vector3d(0.3, 1.0, -0.4), 2.0 * kDeg,
                                                       Eigen::Vector3d(0.02, -0.012, 0.015));
  const Transform3d T_b = T_a * delta;
  const Rendered a = Render(room, T_a), b = Render(room, T_b);
  const ModelView model = ModelViewFromFrame(a.depth, a.color, Camera(), T_a);
  for (float photo : {0.0f, 0.1f}) {
    TrackingConfig cfg;
    cfg.photometric_weight = photo;
    RgbdTracker tracker(cfg, pool);
    const TrackResult r = tracker.Track(Input(b), model, T_a);
    const double te = TransErr(r.T_world_cam, T_b), re = RotErrDeg(r.T_world_cam, T_b);
    std::printf(
        "photometric weight %.2f: error %.4f mm, %.5f deg, %d iterations, inliers %.3f, "
        "rms %.3f mm / %.4f\n",
        photo, te * 1e3, re, r.iterations, r.inlier_ratio, r.rms_geometric_m * 1e3,
        r.rms_photometric);
    EXPECT_TRUE(r.ok) << r.message;
    EXPECT_LT(te, 1e-3);
    EXPECT_LT(re, 0.05);
    EXPECT_GT(r.inlier_ratio, 0.8);
    // The start was off by 2 deg and 2.8 cm: the tracker must have moved.
    EXPECT_GT(TransErr(T_a, T_b), 0.02);
  }
}

TEST_F(TrackerTest, PhotometricTermAloneConstrainsTextureOnPlane) {
  // A textured wall: geometry leaves sliding along it and turning about its normal free; the
  // intensity pins them.
  const Scene wall{false};
  const Transform3d T_a = LookPose({0.5, 0, 0}, 0);
  const Transform3d delta = Transform3d::FromAxisAngle(Eigen::Vector3d(0, 0, 1), 1.0 * kDeg,
                                                       Eigen::Vector3d(0.01, 0.005, 0.0));
  const Transform3d T_b = T_a * delta;
  const Rendered a = Render(wall, T_a), b = Render(wall, T_b);
  const ModelView model = ModelViewFromFrame(a.depth, a.color, Camera(), T_a);
  TrackingConfig cfg;
  cfg.photometric_weight = 1.0f;
  RgbdTracker tracker(cfg, pool);
  const TrackResult r = tracker.Track(Input(b), model, T_a);
  std::printf("textured wall: error %.4f mm, %.5f deg\n", TransErr(r.T_world_cam, T_b) * 1e3,
              RotErrDeg(r.T_world_cam, T_b));
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_LT(TransErr(r.T_world_cam, T_b), 1e-3);
  EXPECT_LT(RotErrDeg(r.T_world_cam, T_b), 0.05);
}

TEST_F(TrackerTest, GyroPriorFixesRotationAboutPlaneNormal) {
  // An untextured wall seen head-on: the turn about its normal is invisible to geometry.
  const Scene wall{false};
  const Transform3d T_a = LookPose({0.5, 0, 0}, 0);
  const Transform3d delta =
      Transform3d::FromAxisAngle(Eigen::Vector3d(0, 0, 1), 3.0 * kDeg) *
      Transform3d::FromAxisAngle(Eigen::Vector3d(1, 0, 0), 1.0 * kDeg, Eigen::Vector3d(0, 0, 0.01));
  const Transform3d T_b = T_a * delta;
  const Rendered a = Render(wall, T_a, false), b = Render(wall, T_b, false);
  const ModelView model = ModelViewFromFrame(a.depth, a.color, Camera(), T_a);
  RgbdTracker tracker(TrackingConfig{}, pool);

  const TrackResult blind = tracker.Track(Input(b), model, T_a);
  TrackingInput with_gyro = Input(b);
  const double sigma_rad = 0.1 * kDeg;
  with_gyro.gyro = GyroPrior{delta.R, 1.0 / (sigma_rad * sigma_rad)};
  const TrackResult guided = tracker.Track(with_gyro, model, T_a);
  std::printf("wall: rotation error %.4f deg without gyro, %.5f deg with it\n",
              RotErrDeg(blind.T_world_cam, T_b), RotErrDeg(guided.T_world_cam, T_b));
  EXPECT_GT(RotErrDeg(blind.T_world_cam, T_b), 2.0);  // the view is degenerate indeed
  EXPECT_TRUE(guided.ok) << guided.message;
  EXPECT_LT(RotErrDeg(guided.T_world_cam, T_b), 0.05);
  // Distance to the wall is observed: it is right with or without the prior.
  const Eigen::Vector3d ax = T_b.R.col(2);
  EXPECT_NEAR(guided.T_world_cam.t.dot(ax), T_b.t.dot(ax), 1e-3);
}

TEST_F(TrackerTest, ViewThatDoesNotOverlapIsLost) {
  const Transform3d T_a = LookPose({0.2, 0, 0}, 0);
  const Transform3d T_b = LookPose({-1.0, 0, 0}, 180);  // the opposite wall
  const Rendered a = Render(room, T_a), b = Render(room, T_b);
  const ModelView model = ModelViewFromFrame(a.depth, a.color, Camera(), T_a);
  RgbdTracker tracker(TrackingConfig{}, pool);
  const TrackResult r = tracker.Track(Input(b), model, T_a);
  std::printf("no overlap: status %d, inliers %.3f, rms %.4f m: %s\n", static_cast<int>(r.status),
              r.inlier_ratio, r.rms_geometric_m, r.message.c_str());
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.status, TrackStatus::kOk);
  EXPECT_NE(r.status, TrackStatus::kBadInput);
  EXPECT_FALSE(r.message.empty());
}

TEST_F(TrackerTest, RelocalisesAgainstKeyframeAfterJump) {
  // Keyframes while panning from yaw 0 to 100 degrees; then the camera jumps to near the
  // 60-degree keyframe while the tracker still believes it is at yaw 0.
  KeyframeStore store;
  ModelView view;
  for (int k = 0; k <= 5; ++k) {
    const Transform3d T = LookPose({0, 0, 0}, 20.0 * k, -5);
    ASSERT_TRUE(store.ShouldAdd(T)) << k;
    const Rendered r = Render(room, T);
    ModelViewFromFrame(r.depth.view(), r.color.view(), Camera(), T, pool, view);
    EXPECT_EQ(store.Add(view), static_cast<std::size_t>(k));
    EXPECT_FALSE(store.ShouldAdd(T * Transform3d::FromAxisAngle(Eigen::Vector3d::UnitY(), 0.05)));
  }
  const Transform3d T_last = LookPose({0, 0, 0}, 0, -5);
  const Transform3d T_true =
      LookPose({0, 0, 0}, 60, -5) *
      Transform3d::FromAxisAngle(Eigen::Vector3d(0.2, 1, 0.1), 2.0 * kDeg, {0.03, 0.01, -0.02});
  const Rendered b = Render(room, T_true);
  TrackingConfig cfg;
  cfg.relocalise_tries = 6;
  RgbdTracker tracker(cfg, pool);
  const TrackResult lost = tracker.Track(Input(b), store[0], T_last);
  EXPECT_FALSE(lost.ok);
  const TrackResult found = tracker.Relocalise(Input(b), store, T_last);
  std::printf("relocalised on keyframe %d: error %.4f mm, %.5f deg, inliers %.3f\n", found.keyframe,
              TransErr(found.T_world_cam, T_true) * 1e3, RotErrDeg(found.T_world_cam, T_true),
              found.inlier_ratio);
  EXPECT_TRUE(found.ok) << found.message;
  EXPECT_EQ(found.keyframe, 3);
  EXPECT_LT(TransErr(found.T_world_cam, T_true), 2e-3);
  EXPECT_LT(RotErrDeg(found.T_world_cam, T_true), 0.1);
}

TEST_F(TrackerTest, KeyframeOrderIsNearestFirst) {
  KeyframeStore store(KeyframeConfig{.min_translation_m = 0.2, .capacity = 3});
  ModelView v;
  for (double x : {0.0, 1.0, 2.0, 3.0}) {
    v.T_world_ref = Transform3d::FromRt(Eigen::Matrix3d::Identity(), {x, 0, 0});
    store.Add(v);
  }
  ASSERT_EQ(store.size(), 3u);  // the oldest (x = 0) was replaced by x = 3
  std::vector<std::size_t> order;
  store.Nearest(Transform3d::FromRt(Eigen::Matrix3d::Identity(), {2.2, 0, 0}), 3, order);
  ASSERT_EQ(order.size(), 3u);
  EXPECT_DOUBLE_EQ(store[order[0]].T_world_ref.t.x(), 2.0);
  EXPECT_DOUBLE_EQ(store[order[1]].T_world_ref.t.x(), 3.0);
  EXPECT_DOUBLE_EQ(store[order[2]].T_world_ref.t.x(), 1.0);
}

TEST_F(TrackerTest, BadInputNamesTheField) {
  const Rendered a = Render(room, LookPose({0, 0, 0}, 0));
  const ModelView model = ModelViewFromFrame(a.depth, a.color, Camera(), Transform3d{});
  RgbdTracker tracker(TrackingConfig{}, pool);
  const ColorImage small(320, 240);
  TrackingInput in = Input(a);
  in.color = small.view();
  TrackResult r = tracker.Track(in, model, Transform3d{});
  EXPECT_EQ(r.status, TrackStatus::kBadInput);
  EXPECT_NE(r.message.find("colour is 320 x 240"), std::string::npos) << r.message;
  in = Input(a);
  in.intrinsics.fx = -1;
  r = tracker.Track(in, model, Transform3d{});
  EXPECT_EQ(r.status, TrackStatus::kBadInput);
  EXPECT_NE(r.message.find("fx"), std::string::npos) << r.message;
}

}  // namespace
}  // namespace telemesh::tracking
