#include "telemesh/io/rig_folder.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"

namespace telemesh::io {
namespace {

Rig SmallRig() {
  Rig rig;
  for (const char* name : {"front", "back"}) {
    SensorCalibration s;
    s.name = name;
    s.depth_camera.intrinsics = {32, 24, 30, 30, 15.5, 11.5};
    s.color_camera = s.depth_camera;
    rig.sensors.push_back(s);
  }
  return rig;
}

RGBDFrame MakeFrame(std::uint32_t sensor, std::int64_t t, bool with_mask) {
  RGBDFrame f;
  f.sensor_id = sensor;
  f.t_capture_ns = t;
  f.depth.raw = Image<std::uint16_t>(32, 24);
  for (std::size_t i = 0; i < f.depth.raw.size(); ++i)
    f.depth.raw.data()[i] = static_cast<std::uint16_t>(i * 37 + t);
  f.color = ColorImage(32, 24, Rgb8{10, 200, 30});
  if (with_mask) f.mask = MaskImage(32, 24, 255);
  return f;
}

TEST(RigFolder, WriteThenReadGivesTheSameFrames) {
  telemesh::testing::ScratchDir dir;
  RigFolderWriteOptions opt;
  opt.color_extension = ".png";
  auto w = RigFolderWriter::Create(dir.path(), SmallRig(), opt);
  ASSERT_TRUE(w) << w.error().message;
  ASSERT_TRUE(w->Write(0, MakeFrame(0, 1000, true)));
  ASSERT_TRUE(w->Write(0, MakeFrame(1, 1001, false)));
  ASSERT_TRUE(w->Write(1, MakeFrame(0, 34000, false)));  // camera 1 missing from frame 1
  ASSERT_TRUE(w->Close());

  auto src = RigFolderSource::Open(dir.path());
  ASSERT_TRUE(src) << src.error().message;
  EXPECT_EQ((*src)->size(), 2);
  EXPECT_EQ((*src)->rig().sensors[1].name, "back");
  FrameSet set;
  ASSERT_TRUE(*(*src)->Next(set));
  ASSERT_EQ(set.frames.size(), 2u);
  EXPECT_EQ(set.frames[0].depth.raw, MakeFrame(0, 1000, true).depth.raw);
  EXPECT_EQ(set.frames[0].color, MakeFrame(0, 1000, true).color);
  EXPECT_EQ(set.frames[0].mask, MakeFrame(0, 1000, true).mask);
  EXPECT_TRUE(set.frames[1].mask.empty());
  EXPECT_EQ(set.frames[1].t_capture_ns, 1001);
  ASSERT_TRUE(*(*src)->Next(set));
  EXPECT_EQ(set.frames.size(), 1u);
  EXPECT_EQ(set.index, 1);
  EXPECT_FALSE(*(*src)->Next(set));
}

TEST(RigFolder, ImuSamplesRoundTripThroughImuCsv) {
  telemesh::testing::ScratchDir dir;
  Rig rig = SmallRig();
  rig.T_rig_imu = Transform3d::FromAxisAngle(Eigen::Vector3d(0.2, -1.0, 0.4), 0.3,
                                             Eigen::Vector3d(0.01, -0.02, 0.035));
  auto w = RigFolderWriter::Create(dir.path(), rig);
  ASSERT_TRUE(w) << w.error().message;
  std::vector<ImuSample> all;
  for (int k = 0; k < 3; ++k) {
    FrameSet set;
    set.index = k;
    set.t_ns = 33'333'333LL * k;
    set.frames.push_back(MakeFrame(0, set.t_ns, false));
    set.imu.clear();
    // Samples every 5 ms in (t(k - 1), t(k)], with values whose decimals do not terminate.
    const std::int64_t first = k == 0 ? 0 : (33'333'333LL * (k - 1) / 5'000'000 + 1) * 5'000'000;
    for (std::int64_t t = first; t <= set.t_ns; t += 5'000'000) {
      const double x = static_cast<double>(t) * 1e-9;
      set.imu.push_back({t, Eigen::Vector3d(std::sin(x) / 3.0, 9.80665 + x / 7.0, -1e-5 / 3.0),
                         Eigen::Vector3d(1.0 / 3.0, -x * x, 2e-7 * std::exp(x))});
    }
    all.insert(all.end(), set.imu.begin(), set.imu.end());
    ASSERT_TRUE(w->Write(set));
  }
  ASSERT_TRUE(w->Close());
  ASSERT_GT(all.size(), 10u);

  auto src = RigFolderSource::Open(dir.path());
  ASSERT_TRUE(src) << src.error().message;
  ASSERT_TRUE((*src)->rig().T_rig_imu.has_value());
  EXPECT_LT(((*src)->rig().T_rig_imu->R - rig.T_rig_imu->R).norm(), 1e-12);
  EXPECT_LT(((*src)->rig().T_rig_imu->t - rig.T_rig_imu->t).norm(), 1e-15);
  std::vector<ImuSample> read;
  FrameSet set;
  std::int64_t previous = -1;
  while (*(*src)->Next(set)) {
    for (const ImuSample& m : set.imu) {
      EXPECT_GT(m.t_ns, previous);
      EXPECT_LE(m.t_ns, set.t_ns);  // the samples since the previous set
      previous = m.t_ns;
    }
    read.insert(read.end(), set.imu.begin(), set.imu.end());
  }
  ASSERT_EQ(read.size(), all.size());
  for (std::size_t i = 0; i < all.size(); ++i) {
    EXPECT_EQ(read[i].t_ns, all[i].t_ns);
    EXPECT_EQ(read[i].accel, all[i].accel) << i;  // exact: shortest round-trip decimals
    EXPECT_EQ(read[i].gyro, all[i].gyro) << i;
  }
}

TEST(RigFolder, FolderWithoutImuCsvHasNoSamplesAndBadImuLinesNameTheLine) {
  telemesh::testing::ScratchDir dir;
  auto w = RigFolderWriter::Create(dir.path(), SmallRig());
  ASSERT_TRUE(w);
  ASSERT_TRUE(w->Write(0, MakeFrame(0, 1000, false)));
  ASSERT_TRUE(w->Close());
  {
    auto src = RigFolderSource::Open(dir.path());
    ASSERT_TRUE(src) << src.error().message;
    EXPECT_FALSE((*src)->rig().T_rig_imu.has_value());
    FrameSet set;
    set.imu.resize(3);  // reused buffers are cleared
    ASSERT_TRUE(*(*src)->Next(set));
    EXPECT_TRUE(set.imu.empty());
  }
  ASSERT_TRUE(WriteFileAtomic(dir.path() / "imu.csv",
                              std::string(kImuCsvHeader) + "\n0,1,2,3,4,5,6\n5,1,2,x,4,5,6\n"));
  auto src = RigFolderSource::Open(dir.path());
  ASSERT_FALSE(src);
  EXPECT_NE(src.error().message.find("imu.csv:3"), std::string::npos) << src.error().message;
  EXPECT_NE(src.error().message.find("az 'x'"), std::string::npos) << src.error().message;
}

TEST(RigFolder, BadIndexLinesNameTheLine) {
  telemesh::testing::ScratchDir dir;
  {
    auto w = RigFolderWriter::Create(dir.path(), SmallRig());
    ASSERT_TRUE(w);
  }
  const auto csv = dir.path() / "frames.csv";
  ASSERT_TRUE(WriteFileAtomic(
      csv, std::string_view("frame,sensor,t_capture_ns,depth,color,mask\n0,7,0,a.png,,\n")));
  auto src = RigFolderSource::Open(dir.path());
  ASSERT_FALSE(src);
  EXPECT_EQ(src.error().message, csv.string() + ":2: sensor '7' is not one of the rig's 2 sensors");
  ASSERT_TRUE(WriteFileAtomic(
      csv,
      std::string_view("frame,sensor,t_capture_ns,depth,color,mask\n0,0,0,../../etc/passwd,,\n")));
  src = RigFolderSource::Open(dir.path());
  ASSERT_FALSE(src);
  EXPECT_EQ(src.error().message,
            csv.string() + ":2: depth path '../../etc/passwd' is not a path inside the folder");
}

TEST(RigFolder, MissingImageIsAnErrorNamingTheFile) {
  telemesh::testing::ScratchDir dir;
  auto w = RigFolderWriter::Create(dir.path(), SmallRig());
  ASSERT_TRUE(w);
  ASSERT_TRUE(w->Write(0, MakeFrame(0, 0, false)));
  ASSERT_TRUE(w->Close());
  std::filesystem::remove(dir.path() / "front" / "depth" / "000000.png");
  auto src = RigFolderSource::Open(dir.path());
  ASSERT_TRUE(src);
  FrameSet set;
  auto r = (*src)->Next(set);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  EXPECT_NE(r.error().message.find("front/depth/000000.png"), std::string::npos)
      << r.error().message;
}

}  // namespace
}  // namespace telemesh::io
