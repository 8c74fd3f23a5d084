// zstd depth (.depth.zst): exact round trips with and without the predictor, smaller than PNG on
// real depth, headers checked before anything is allocated, and the rig folder writes and reads it
// with ground truth.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>

#include <fmt/format.h>

#include "support/test_data.hpp"
#include "telemesh/io/depth_zstd.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/replay.hpp"
#include "telemesh/io/rig_folder.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

// Depth with holes (0), steps and noise: the cases a predictor can get wrong.
Image<std::uint16_t> Synthetic(int w, int h) {
  Image<std::uint16_t> d(w, h);
  std::uint32_t state = 12345;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      state = state * 1664525u + 1013904223u;
      const int noise = static_cast<int>(state >> 29);
      int v = 900 + 2 * x + 3 * y + noise;
      if (x > w / 2) v += 1500;         // a depth edge
      if ((x + y) % 17 == 0) v = 0;     // holes
      if (x == 3 && y == 2) v = 65535;  // the largest value
      d(x, y) = static_cast<std::uint16_t>(v);
    }
  }
  return d;
}

TEST(DepthZstd, RoundTripIsExactWithAndWithoutPredictor) {
  const Image<std::uint16_t> d = Synthetic(97, 61);
  for (bool predict : {true, false}) {
    DepthZstdOptions o;
    o.predict = predict;
    auto bytes = EncodeDepthZstd(d.view(), 5000.0f, o);
    ASSERT_TRUE(bytes) << bytes.error().message;
    DepthZstdHeader hd;
    auto back = DecodeDepthZstd(*bytes, &hd);
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(*back, d) << "predict " << predict;
    EXPECT_EQ(hd.width, 97);
    EXPECT_EQ(hd.height, 61);
    EXPECT_EQ(hd.units_per_m, 5000.0f);
    EXPECT_EQ(hd.predicted, predict);
  }
  // A sub-view with a stride encodes only its pixels; decoding into a reused, larger image gives
  // the same.
  const ImageView<const std::uint16_t> sub = d.view().Sub(5, 7, 40, 30);
  auto bytes = EncodeDepthZstd(sub, 1000.0f);
  ASSERT_TRUE(bytes);
  Image<std::uint16_t> reused(200, 200, 7);
  std::vector<std::uint8_t> scratch;
  ASSERT_TRUE(DecodeDepthZstdInto(*bytes, reused, scratch));
  ASSERT_EQ(reused.width(), 40);
  for (int y = 0; y < 30; ++y)
    for (int x = 0; x < 40; ++x) ASSERT_EQ(reused(x, y), sub(x, y)) << x << "," << y;
}

TEST(DepthZstd, PredictorBeatsPngOnRealDepth) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  std::size_t png = 0, zst = 0, raw = 0;
  for (int i = 0; i < 5; ++i) {
    const fs::path p = dir / fmt::format("frame-{:06d}.depth.png", i * 10);
    auto d = ReadDepthPng(p);
    ASSERT_TRUE(d) << d.error().message;
    auto b = EncodeDepthZstd(d->view(), 1000.0f);
    ASSERT_TRUE(b);
    auto back = DecodeDepthZstd(*b);
    ASSERT_TRUE(back);
    ASSERT_EQ(*back, *d);
    zst += b->size();
    DepthZstdOptions plain;
    plain.predict = false;
    raw += EncodeDepthZstd(d->view(), 1000.0f, plain)->size();
    png += EncodePng(d->view(), 6)->size();
  }
  // Measured here: the predictor takes zstd well below PNG (level 6) and below zstd of the raw
  // pixels.
  EXPECT_LT(zst, png * 9 / 10) << "zstd " << zst << " png " << png;
  EXPECT_LT(zst, raw * 8 / 10) << "zstd " << zst << " raw " << raw;
}

std::vector<std::uint8_t> Header(std::uint32_t w, std::uint32_t h, float scale,
                                 std::uint16_t version = 1, std::uint16_t predictor = 0) {
  std::vector<std::uint8_t> b(kDepthZstdHeaderBytes);
  std::memcpy(b.data(), "TMDZ", 4);
  std::memcpy(b.data() + 4, &version, 2);
  std::memcpy(b.data() + 6, &predictor, 2);
  std::memcpy(b.data() + 8, &w, 4);
  std::memcpy(b.data() + 12, &h, 4);
  std::memcpy(b.data() + 16, &scale, 4);
  return b;
}

TEST(DepthZstd, BadHeadersAreRefusedBeforeAllocating) {
  DepthZstdOptions plain;
  plain.predict = false;
  auto good = EncodeDepthZstd(Synthetic(16, 8).view(), 1000.0f, plain);
  ASSERT_TRUE(good);
  // A 10^9 x 10^9 header in front of a real payload.
  std::vector<std::uint8_t> huge = Header(1000000000u, 1000000000u, 1000.0f);
  huge.insert(huge.end(), good->begin() + kDepthZstdHeaderBytes, good->end());
  auto r = DecodeDepthZstd(huge);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kOutOfRange);
  EXPECT_THAT(r.error().message, HasSubstr("1000000000 x 1000000000"));
  // A size that fits the limits but not the payload.
  std::vector<std::uint8_t> wrong = Header(17, 8, 1000.0f);
  wrong.insert(wrong.end(), good->begin() + kDepthZstdHeaderBytes, good->end());
  r = DecodeDepthZstd(wrong);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("holds 256 bytes, 17 x 8 depth needs 272"));
  // Truncated payload, short file, bad magic, version, predictor and scale.
  std::vector<std::uint8_t> cut(good->begin(), good->end() - 5);
  EXPECT_FALSE(DecodeDepthZstd(cut));
  EXPECT_THAT(DecodeDepthZstd(std::span(good->data(), 10)).error().message,
              HasSubstr("shorter than the 20-byte header"));
  std::vector<std::uint8_t> magic = *good;
  magic[0] = 'X';
  EXPECT_THAT(DecodeDepthZstd(magic).error().message, HasSubstr("magic"));
  EXPECT_EQ(DecodeDepthZstd(Header(16, 8, 1000.0f, 2)).error().code, ErrorCode::kUnsupported);
  EXPECT_THAT(DecodeDepthZstd(Header(16, 8, 1000.0f, 1, 7)).error().message,
              HasSubstr("predictor 7"));
  EXPECT_THAT(DecodeDepthZstd(Header(16, 8, -1.0f)).error().message, HasSubstr("depth scale -1"));
  // Predictor 1: a value table that does not increase, or one too short for the ranks.
  auto pred = EncodeDepthZstd(Synthetic(16, 8).view(), 1000.0f);
  ASSERT_TRUE(pred);
  std::uint32_t count;
  std::memcpy(&count, pred->data() + kDepthZstdHeaderBytes, 4);
  ASSERT_GT(count, 2u);
  std::vector<std::uint8_t> swapped = *pred;
  std::swap(swapped[kDepthZstdHeaderBytes + 4], swapped[kDepthZstdHeaderBytes + 6]);
  std::swap(swapped[kDepthZstdHeaderBytes + 5], swapped[kDepthZstdHeaderBytes + 7]);
  EXPECT_THAT(DecodeDepthZstd(swapped).error().message, HasSubstr("does not increase"));
  std::vector<std::uint8_t> big_table = Header(16, 8, 1000.0f, 1, 1);
  const std::uint32_t too_many = 70000;
  big_table.resize(big_table.size() + 4);
  std::memcpy(big_table.data() + kDepthZstdHeaderBytes, &too_many, 4);
  EXPECT_THAT(DecodeDepthZstd(big_table).error().message,
              HasSubstr("value table of 70000 entries"));
  // The file helper names the file.
  telemesh::testing::ScratchDir tmp;
  ASSERT_TRUE(WriteFileAtomic(tmp.path() / "000000.depth.zst", huge));
  auto f = ReadDepthZstd(tmp.path() / "000000.depth.zst");
  ASSERT_FALSE(f);
  EXPECT_THAT(f.error().message, HasSubstr("000000.depth.zst"));
}

Rig OneCameraRig(int w, int h) {
  SensorCalibration s;
  s.name = "cam0";
  s.depth_camera.intrinsics = {w, h, 30.0, 30.0, (w - 1) / 2.0, (h - 1) / 2.0};
  s.color_camera = s.depth_camera;
  s.depth_units_per_m = 1000.0f;
  Rig r;
  r.sensors.push_back(s);
  return r;
}

TEST(RigFolder, ZstdDepthAndGroundTruthRoundTrip) {
  telemesh::testing::ScratchDir tmp;
  const Rig rig = OneCameraRig(40, 30);
  RigFolderWriteOptions o;
  o.depth_format = "zstd";
  auto w = RigFolderWriter::Create(tmp.path(), rig, o);
  ASSERT_TRUE(w) << w.error().message;
  std::vector<FrameSet> sent;
  for (int i = 0; i < 4; ++i) {
    FrameSet set;
    set.index = i;
    set.t_ns = 1'000'000'007LL + i * 33'333'333LL;
    RGBDFrame f;
    f.t_capture_ns = set.t_ns;
    f.depth.raw = Synthetic(40, 30);
    f.depth.raw(1, 1) = static_cast<std::uint16_t>(i);
    f.depth.units_per_m = 1000.0f;
    set.frames.push_back(f);
    if (i != 2) {  // frame 2 has no pose
      set.T_world_rig_gt =
          Transform3d::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(
                                          0.1 * i, Eigen::Vector3d(0.3, 0.4, 0.5).normalized())),
                                      Eigen::Vector3d(0.5 * i, -0.25, 1.0 / 3.0));
    }
    ASSERT_TRUE(w->Write(set));
    sent.push_back(set);
  }
  ASSERT_TRUE(w->Close());
  EXPECT_GT(w->image_bytes(), 0u);
  EXPECT_TRUE(IsFile(tmp.path() / "cam0" / "depth" / "000000.depth.zst"));
  EXPECT_TRUE(IsFile(tmp.path() / "groundtruth.txt"));
  auto opened = OpenSourceWithMeta(tmp.path());
  ASSERT_TRUE(opened) << opened.error().message;
  EXPECT_TRUE(opened->meta.has_ground_truth);
  EXPECT_EQ(opened->meta.frames_with_ground_truth, 3);
  FrameSet got;
  for (const FrameSet& s : sent) {
    auto more = opened->source->Next(got);
    ASSERT_TRUE(more) << more.error().message;
    ASSERT_TRUE(*more);
    EXPECT_EQ(got.t_ns, s.t_ns);
    EXPECT_EQ(got.frames.at(0).depth.raw, s.frames[0].depth.raw);
    ASSERT_EQ(got.T_world_rig_gt.has_value(), s.T_world_rig_gt.has_value()) << s.index;
    if (s.T_world_rig_gt) {
      EXPECT_LT((got.T_world_rig_gt->t - s.T_world_rig_gt->t).norm(), 1e-12);
      EXPECT_LT((got.T_world_rig_gt->R - s.T_world_rig_gt->R).norm(), 1e-12);
    }
  }
}

TEST(RigFolder, ZstdDepthWithTheWrongScaleNamesTheFile) {
  telemesh::testing::ScratchDir tmp;
  const Rig rig = OneCameraRig(16, 8);
  RigFolderWriteOptions o;
  o.depth_format = "zstd";
  {
    auto w = RigFolderWriter::Create(tmp.path(), rig, o);
    ASSERT_TRUE(w);
    FrameSet set;
    RGBDFrame f;
    f.depth.raw = Synthetic(16, 8);
    set.frames.push_back(f);
    ASSERT_TRUE(w->Write(set));
  }
  ASSERT_TRUE(
      WriteDepthZstd(tmp.path() / "cam0/depth/000000.depth.zst", Synthetic(16, 8).view(), 5000.0f));
  auto src = OpenSource(tmp.path());
  ASSERT_TRUE(src);
  FrameSet set;
  auto r = (*src)->Next(set);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message,
              HasSubstr("000000.depth.zst: depth scale 5000 units/m but rig.json says 1000"));
  RigFolderWriteOptions bad;
  bad.depth_format = "tiff";
  EXPECT_FALSE(RigFolderWriter::Create(tmp.path() / "x", rig, bad));
}

TEST(Record, DatasetWithPosesKeepsThemInTheRigFolder) {
  TELEMESH_REQUIRE_DATA(dir, "7scenes_redkitchen_tsdf500");
  telemesh::testing::ScratchDir tmp;
  auto src = OpenSource(dir);
  ASSERT_TRUE(src);
  RigFolderWriteOptions o;
  o.depth_format = "zstd";
  auto stats = RecordToRigFolder(**src, tmp.path(), o, 3);
  ASSERT_TRUE(stats) << stats.error().message;
  auto again = OpenSource(dir);
  auto rec = OpenSourceWithMeta(tmp.path());
  ASSERT_TRUE(again && rec);
  EXPECT_EQ(rec->meta.frames_with_ground_truth, 3);
  FrameSet a, b;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE((*again)->Next(a));
    ASSERT_TRUE(rec->source->Next(b));
    EXPECT_EQ(a.frames[0].depth.raw, b.frames[0].depth.raw);
    ASSERT_TRUE(a.T_world_rig_gt && b.T_world_rig_gt);
    EXPECT_LT((a.T_world_rig_gt->t - b.T_world_rig_gt->t).norm(), 1e-9);
    // 7-Scenes rotations are orthonormal to ~1e-4 only; the TUM quaternion keeps the nearest
    // rotation.
    EXPECT_LT((a.T_world_rig_gt->R - b.T_world_rig_gt->R).norm(), 2e-3);
  }
}

}  // namespace
}  // namespace telemesh::io
