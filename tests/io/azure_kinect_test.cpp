// Azure Kinect: the sample recording decodes to the depth and colour images of its extracted/
// folder, and the factory calibration gives the SDK's mode-specific intrinsics.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/azure_kinect.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace {
using ::testing::HasSubstr;

TEST(AzureKinect, CalibrationGivesModeSpecificIntrinsicsAndExtrinsics) {
  TELEMESH_REQUIRE_DATA(dir, "azure_kinect_1frame_pyk4a");
  auto text = ReadFileText(dir / "calibration.json");
  ASSERT_TRUE(text);
  auto cal = ParseAzureKinectCalibration(*text, 640, 576, 1280, 720);
  ASSERT_TRUE(cal) << cal.error().message;
  const PinholeIntrinsics& d = cal->depth_camera.intrinsics;
  // cx = 0.5129698 * 1024 - 192 - 0.5 (SDK: scale, crop, pixel-centre).
  EXPECT_NEAR(d.cx, 0.5129697918891907 * 1024 - 192.5, 1e-9);
  EXPECT_NEAR(d.fx, 0.4927808940410614 * 1024, 1e-9);
  const PinholeIntrinsics& c = cal->color_camera.intrinsics;
  EXPECT_EQ(c.width, 1280);
  EXPECT_NEAR(c.cy, 0.5066176056861877 * 960 - 120.5, 1e-9);
  EXPECT_NEAR(cal->T_color_depth.t.x(), -0.0320834, 1e-6);  // SOURCE.md: about -32 mm in x
  EXPECT_FALSE(cal->depth_camera.distortion.IsZero());
  EXPECT_FALSE(ParseAzureKinectCalibration(*text, 600, 400, 0, 0));  // not a depth mode
}

TEST(AzureKinect, RecordingDecodesToTheExtractedImages) {
  TELEMESH_REQUIRE_DATA(dir, "azure_kinect_1frame_pyk4a");
  if (!AzureKinectMkvSupported()) GTEST_SKIP() << "built without FFmpeg (libavformat-dev)";
  auto s = OpenSourceWithMeta(dir / "recording.mkv");
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->meta.format, "azure-kinect-mkv");
  EXPECT_EQ(s->source->size(), 1);
  FrameSet set;
  auto more = s->source->Next(set);
  ASSERT_TRUE(more) << more.error().message;
  ASSERT_TRUE(*more);
  const RGBDFrame& f = set.frames.at(0);
  auto depth = ReadDepthPng(dir / "extracted" / "depth_640x576_mm.png");
  ASSERT_TRUE(depth);
  EXPECT_EQ(f.depth.raw, *depth);
  auto color = ReadColorImage(dir / "extracted" / "color_1280x720.jpg");
  ASSERT_TRUE(color);
  EXPECT_EQ(f.color, *color);
  auto end = s->source->Next(set);
  ASSERT_TRUE(end);
  EXPECT_FALSE(*end);
}

TEST(AzureKinect, IrTrackMatchesExtractedAndImuSamplesArePlausible) {
  TELEMESH_REQUIRE_DATA(dir, "azure_kinect_1frame_pyk4a");
  if (!AzureKinectMkvSupported()) GTEST_SKIP() << "built without FFmpeg (libavformat-dev)";
  auto s = AzureKinectSource::Open(dir / "recording.mkv", {});
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_TRUE((*s)->has_ir());
  FrameSet set;
  auto more = (*s)->Next(set);
  ASSERT_TRUE(more) << more.error().message;
  ASSERT_TRUE(*more);
  auto ir = ReadDepthPng(dir / "extracted" / "ir_640x576.png");
  ASSERT_TRUE(ir);
  EXPECT_EQ((*s)->ir(), *ir);
  // SOURCE.md: one IMU block. The device sat on a table: the accelerometer reads gravity, the gyro
  // almost nothing.
  const std::vector<ImuSample>& imu = (*s)->imu();
  ASSERT_FALSE(imu.empty());
  for (const ImuSample& m : imu) {
    EXPECT_NEAR(m.acc_m_s2.norm(), 9.81, 0.5);
    EXPECT_LT(m.gyro_rad_s.norm(), 0.1);
    EXPECT_GT(m.acc_t_ns, 0);
    EXPECT_GT(m.gyro_t_ns, 0);
  }
  auto end = (*s)->Next(set);
  ASSERT_TRUE(end);
  EXPECT_FALSE(*end);
}

TEST(AzureKinect, ImuBlockOfAWrongSizeIsAnError) {
  std::vector<std::uint8_t> b(41, 0);
  auto r = ParseAzureKinectImuBlock(b, "x.mkv");
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("x.mkv: IMU block of 41 bytes"));
  b.resize(80);
  auto ok = ParseAzureKinectImuBlock(b, "x.mkv");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->size(), 2u);
}

TEST(BadInput, TruncatedOrGarbageMkvNamesTheFile) {
  TELEMESH_REQUIRE_DATA(dir, "azure_kinect_1frame_pyk4a");
  if (!AzureKinectMkvSupported()) GTEST_SKIP() << "built without FFmpeg (libavformat-dev)";
  telemesh::testing::ScratchDir tmp;
  auto bytes = ReadFileBytes(dir / "recording.mkv");
  ASSERT_TRUE(bytes);
  // Cut inside the depth block: the capture's depth payload is short.
  std::vector<std::uint8_t> cut(
      bytes->begin(), bytes->begin() + static_cast<std::ptrdiff_t>(bytes->size() * 2 / 5));
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "cut.mkv", cut));
  auto s = OpenSource(tmp.path() / "cut.mkv");
  std::string message;
  if (!s) {
    message = s.error().message;
  } else {
    FrameSet set;
    auto r = (*s)->Next(set);
    if (!r) message = r.error().message;
  }
  EXPECT_THAT(message, HasSubstr("cut.mkv"));
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "junk.mkv",
                              std::string_view("this is not a matroska file at all")));
  auto junk = OpenSource(tmp.path() / "junk.mkv");
  ASSERT_FALSE(junk);
  EXPECT_THAT(junk.error().message, HasSubstr("junk.mkv"));
}

}  // namespace
}  // namespace telemesh::io
