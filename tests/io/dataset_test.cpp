// Dataset readers on the real recordings in ../shared/data (skipped, visibly, when absent):
// ground-truth poses are applied the right way round, and the metadata matches each folder's
// SOURCE.md.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include <fmt/format.h>

#include "support/test_data.hpp"
#include "telemesh/io/datasets.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/rig_folder.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/io/trajectory.hpp"

namespace telemesh::io {
namespace {

// Back-projects every `step`-th pixel (optionally only masked ones) into the world with the frame's
// GT pose.
std::vector<Eigen::Vector3d> WorldPoints(const FrameSet& set, const Rig& rig,
                                         const Transform3d& T_world_cam, int step,
                                         bool masked_only) {
  const RGBDFrame& f = set.frames.at(0);
  const PinholeIntrinsics& k = rig.sensors[0].depth_camera.intrinsics;
  std::vector<Eigen::Vector3d> out;
  for (int v = 0; v < f.depth.height(); v += step) {
    for (int u = 0; u < f.depth.width(); u += step) {
      if (masked_only && f.mask(u, v) == 0) continue;
      const double z = f.depth.MetresAt(u, v);
      if (z <= 0) continue;
      const Eigen::Vector3d p((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z);
      out.push_back(T_world_cam * p);
    }
  }
  return out;
}

// Nearest-neighbour distances from `query` into `ref` through a hash grid of `cell` metres;
// distances beyond one cell are reported as +inf.
class Grid {
 public:
  Grid(const std::vector<Eigen::Vector3d>& pts, double cell) : pts_(pts), cell_(cell) {
    for (std::size_t i = 0; i < pts.size(); ++i) map_[Key(Cell(pts[i]))].push_back(i);
  }
  double Nearest(const Eigen::Vector3d& q) const {
    const Eigen::Vector3i c = Cell(q);
    double best = INFINITY;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = map_.find(Key(c + Eigen::Vector3i(dx, dy, dz)));
          if (it == map_.end()) continue;
          for (std::size_t i : it->second) best = std::min(best, (pts_[i] - q).norm());
        }
    return best <= cell_ ? best : INFINITY;
  }

 private:
  Eigen::Vector3i Cell(const Eigen::Vector3d& p) const {
    return (p / cell_).array().floor().cast<int>();
  }
  static std::int64_t Key(const Eigen::Vector3i& c) {
    return (static_cast<std::int64_t>(c.x()) * 73856093) ^
           (static_cast<std::int64_t>(c.y()) * 19349663) ^
           (static_cast<std::int64_t>(c.z()) * 83492791);
  }
  std::vector<Eigen::Vector3d> pts_;
  double cell_;
  std::unordered_map<std::int64_t, std::vector<std::size_t>> map_;
};

double FractionWithin(const std::vector<Eigen::Vector3d>& q, const Grid& g, double d) {
  std::size_t n = 0;
  for (const auto& p : q) n += g.Nearest(p) <= d;
  return q.empty() ? 0.0 : static_cast<double>(n) / static_cast<double>(q.size());
}

Status ReadFrame(FrameSource& src, std::size_t i, FrameSet& out) {
  auto* indexed = dynamic_cast<IndexedSource*>(&src);
  if (!indexed) return MakeError(ErrorCode::kInternal, "not indexed");
  return indexed->Read(i, out);
}

TEST(SevenScenes, MetadataMatchesSource) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  auto s = OpenSourceWithMeta(dir);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "7scenes");
  EXPECT_EQ(s->source->size(), 500);
  EXPECT_TRUE(s->meta.has_ground_truth);
  EXPECT_EQ(s->meta.frames_with_ground_truth, 500);
  const PinholeIntrinsics& k = s->source->rig().sensors[0].depth_camera.intrinsics;
  EXPECT_EQ(k.width, 640);
  EXPECT_EQ(k.height, 480);
  EXPECT_DOUBLE_EQ(k.fx, 585);
  EXPECT_DOUBLE_EQ(k.fy, 585);
  EXPECT_DOUBLE_EQ(k.cx, 320);
  EXPECT_DOUBLE_EQ(k.cy, 240);
  EXPECT_FLOAT_EQ(s->source->rig().sensors[0].depth_units_per_m, 1000.0f);
}

TEST(SevenScenes, Frame10WithItsPoseLandsOnFrame0) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  auto src = OpenSource(dir);
  ASSERT_TRUE(src) << src.error().message;
  FrameSet f0, f10;
  ASSERT_TRUE(ReadFrame(**src, 0, f0));
  ASSERT_TRUE(ReadFrame(**src, 10, f10));
  ASSERT_TRUE(f0.T_world_rig_gt && f10.T_world_rig_gt);
  const Rig& rig = (*src)->rig();
  const auto ref = WorldPoints(f0, rig, *f0.T_world_rig_gt, 1, false);
  const Grid grid(ref, 0.01);
  const double right =
      FractionWithin(WorldPoints(f10, rig, *f10.T_world_rig_gt, 4, false), grid, 0.01);
  // The wrong way round (world-to-camera) must be much worse: this is what proves the direction.
  const double inverse =
      FractionWithin(WorldPoints(f10, rig, f10.T_world_rig_gt->Inverse(), 4, false), grid, 0.01);
  RecordProperty("within_1cm_gt_pose", std::to_string(right));
  RecordProperty("within_1cm_inverse_pose", std::to_string(inverse));
  EXPECT_GT(right, 0.5);
  EXPECT_LT(inverse, right - 0.2);
}

TEST(UvaPerson360, MaskedPersonPointsOfFrames0And5AgreeAfterPoses) {
  TELEMESH_REQUIRE_DATA(dir, "uva_kinect_person_360");
  auto s = OpenSourceWithMeta(dir);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "opencv-xml");
  EXPECT_EQ(s->source->size(), 100);
  EXPECT_TRUE(s->meta.has_masks);
  const PinholeIntrinsics& k = s->source->rig().sensors[0].depth_camera.intrinsics;
  EXPECT_DOUBLE_EQ(k.fx, 525);
  EXPECT_DOUBLE_EQ(k.cx, 320);
  EXPECT_DOUBLE_EQ(k.cy, 240);
  FrameSet f0, f5;
  ASSERT_TRUE(ReadFrame(*s->source, 0, f0));
  ASSERT_TRUE(ReadFrame(*s->source, 5, f5));
  ASSERT_FALSE(f0.frames[0].mask.empty());
  const Rig& rig = s->source->rig();
  const auto ref = WorldPoints(f0, rig, *f0.T_world_rig_gt, 1, true);
  ASSERT_GT(ref.size(), 10000u);
  const Grid grid(ref, 0.05);
  auto median = [&](const Transform3d& T) {
    std::vector<double> d;
    for (const auto& p : WorldPoints(f5, rig, T, 2, true)) d.push_back(grid.Nearest(p));
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
    return d[d.size() / 2];
  };
  const double with_pose = median(*f5.T_world_rig_gt);
  RecordProperty("median_nn_m_with_poses", std::to_string(with_pose));
  RecordProperty("median_nn_m_frame0_pose", std::to_string(median(*f0.T_world_rig_gt)));
  EXPECT_LT(with_pose, 0.003);
  EXPECT_GT(median(*f0.T_world_rig_gt),
            2 * with_pose);  // frame 0's pose for frame 5: the person has turned
}

TEST(Redwood, Open3dTestDataReadsWithTrajectoryAndPrimesenseIntrinsics) {
  TELEMESH_REQUIRE_DATA(dir, "open3d_testdata_rgbd");
  auto s = OpenSourceWithMeta(dir);  // the sequence is in RGBD/, one level down
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "redwood");
  EXPECT_EQ(s->source->size(), 5);
  EXPECT_EQ(s->meta.frames_with_ground_truth, 5);
  const PinholeIntrinsics& k = s->source->rig().sensors[0].depth_camera.intrinsics;
  EXPECT_DOUBLE_EQ(k.fx, 525);
  EXPECT_DOUBLE_EQ(k.cx, 319.5);
  FrameSet f0, f4;
  ASSERT_TRUE(ReadFrame(*s->source, 0, f0));
  ASSERT_TRUE(ReadFrame(*s->source, 4, f4));
  const Rig& rig = s->source->rig();
  const Grid grid(WorldPoints(f0, rig, *f0.T_world_rig_gt, 1, false), 0.02);
  EXPECT_GT(FractionWithin(WorldPoints(f4, rig, *f4.T_world_rig_gt, 4, false), grid, 0.02),
            0.9);  // SOURCE.md: 97%
}

TEST(IclNuim, SlambookFolderHasScale5000AndFlipsNegativeFy) {
  TELEMESH_REQUIRE_DATA(dir, "slambook2_icl_livingroom5");
  auto s = OpenSourceWithMeta(dir);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "icl-nuim");
  EXPECT_EQ(s->source->size(), 5);
  const SensorCalibration& cal = s->source->rig().sensors[0];
  EXPECT_FLOAT_EQ(cal.depth_units_per_m, 5000.0f);
  EXPECT_DOUBLE_EQ(cal.depth_camera.intrinsics.fy, 480.0);
  ASSERT_TRUE(s->meta.stated_intrinsics);
  EXPECT_DOUBLE_EQ(s->meta.stated_intrinsics->fy, -480.0);
  // With the flip, frames 3 and 1 overlap (SOURCE.md: 38% within 2 cm with fy = -480, 0% the other
  // way).
  FrameSet f1, f3;
  ASSERT_TRUE(ReadFrame(*s->source, 0, f1));
  ASSERT_TRUE(ReadFrame(*s->source, 2, f3));
  const Rig& rig = s->source->rig();
  const Grid grid(WorldPoints(f1, rig, *f1.T_world_rig_gt, 1, false), 0.02);
  EXPECT_GT(FractionWithin(WorldPoints(f3, rig, *f3.T_world_rig_gt, 4, false), grid, 0.02), 0.2);
}

TEST(OrganizedPcd, OfficeSceneBecomesAFrameWithKinectIntrinsics) {
  TELEMESH_REQUIRE_DATA(dir, "pcl_organized_scenes");
  auto s = OpenSourceWithMeta(dir / "office1.pcd");
  ASSERT_TRUE(s) << s.error().message;
  const PinholeIntrinsics& k = s->source->rig().sensors[0].depth_camera.intrinsics;
  EXPECT_NEAR(k.fx, 525, 0.01);
  EXPECT_NEAR(k.fy, 525, 0.01);
  EXPECT_EQ(k.width, 640);
  FrameSet set;
  auto more = s->source->Next(set);
  ASSERT_TRUE(more && *more);
  EXPECT_FALSE(set.frames[0].color.empty());
  // Milk scene looks down -z: turned, and still a positive-focal camera.
  auto milk = OpenSourceWithMeta(dir / "milk_cartoon_all_small_clorox.pcd");
  ASSERT_TRUE(milk) << milk.error().message;
  EXPECT_NEAR(milk->source->rig().sensors[0].depth_camera.intrinsics.fx, 525, 0.01);
  // An unorganized cloud is not a frame.
  auto model = OpenSource(dir / "milk_model.pcd");
  ASSERT_FALSE(model);
  EXPECT_NE(model.error().message.find("unorganized"), std::string::npos);
}

// A small TUM folder written here: association by nearest timestamp and interpolated ground truth.
TEST(Tum, AssociatesNearestAndInterpolatesGroundTruth) {
  telemesh::testing::ScratchDir tmp;
  const auto& d = tmp.path();
  Image<std::uint16_t> depth(8, 6, 5000);
  ColorImage color(8, 6, Rgb8{1, 2, 3});
  std::string rgb_txt = "# color images\n", depth_txt = "# depth maps\n";
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(WriteDepthPng(d / fmt::format("depth/{}.png", i), depth.view()));
    ASSERT_TRUE(WriteColorImage(d / fmt::format("rgb/{}.png", i), color.view()));
    depth_txt += fmt::format("100.{}00000 depth/{}.png\n", i, i);
    rgb_txt += fmt::format("100.{}05000 rgb/{}.png\n", i, i);  // 5 ms later
  }
  ASSERT_TRUE(WriteFileAtomic(d / "rgb.txt", std::string_view(rgb_txt)));
  ASSERT_TRUE(WriteFileAtomic(d / "depth.txt", std::string_view(depth_txt)));
  ASSERT_TRUE(WriteFileAtomic(d / "groundtruth.txt",
                              std::string_view("99.9 0 0 0 0 0 0 1\n100.3 3 0 0 0 0 0 1\n")));
  SourceOptions opt;
  opt.intrinsics = PinholeIntrinsics{8, 6, 10, 10, 3.5, 2.5};
  opt.gt_max_gap_s = 1.0;
  auto s = OpenSourceWithMeta(d, opt);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "tum");
  ASSERT_EQ(s->source->size(), 3);
  FrameSet set;
  ASSERT_TRUE(*s->source->Next(set));
  ASSERT_TRUE(*s->source->Next(set));
  EXPECT_EQ(set.t_ns, 100'100'000'000);
  ASSERT_TRUE(set.T_world_rig_gt);
  EXPECT_NEAR(set.T_world_rig_gt->t.x(), 1.5,
              1e-9);  // t = 100.1 is half way from 99.9 (x = 0) to 100.3 (x = 3)
  EXPECT_FLOAT_EQ(set.frames[0].depth.MetresAt(0, 0), 1.0f);
  EXPECT_EQ(set.frames[0].color(0, 0), (Rgb8{1, 2, 3}));
}

}  // namespace
}  // namespace telemesh::io

namespace telemesh::io {
namespace {

TEST(RigFolderSource, IsDetectedAndDescribedThroughOpenSource) {
  telemesh::testing::ScratchDir tmp;
  Rig rig;
  SensorCalibration s;
  s.name = "front";
  s.depth_camera.intrinsics = {8, 6, 10, 10, 3.5, 2.5};
  s.color_camera = s.depth_camera;
  rig.sensors.push_back(s);
  auto w = RigFolderWriter::Create(tmp.path(), rig);
  ASSERT_TRUE(w) << w.error().message;
  for (int i = 0; i < 3; ++i) {
    RGBDFrame f;
    f.t_capture_ns = 1000 + i * 33'000'000LL;
    f.depth.raw = Image<std::uint16_t>(8, 6, 1500);
    f.mask = MaskImage(8, 6, 255);
    ASSERT_TRUE(w->Write(i, f));
  }
  ASSERT_TRUE(w->Close());
  auto d = DetectSourceFormat(tmp.path());
  ASSERT_TRUE(d) << d.error().message;
  EXPECT_EQ(*d, "rig-folder");
  auto o = OpenSourceWithMeta(tmp.path());
  ASSERT_TRUE(o) << o.error().message;
  EXPECT_EQ(o->meta.frames, 3);
  EXPECT_TRUE(o->meta.has_masks);
  EXPECT_FALSE(o->meta.has_color);
  EXPECT_EQ(o->meta.t_last_ns - o->meta.t_first_ns, 66'000'000);
}

}  // namespace
}  // namespace telemesh::io
