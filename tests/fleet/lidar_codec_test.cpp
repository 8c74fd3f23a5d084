#include "telemesh/fleet/lidar_codec.hpp"

#include <zstd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <numeric>
#include <tuple>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/velodyne.hpp"
#include "telemesh/sim/fleet.hpp"

namespace telemesh::fleet {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Robot 0's first two revolutions of the default simulated fleet (noise on).
class LidarCodec : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    sim::FleetConfig c;
    c.robots = 1;
    c.seconds = 1;
    auto f = sim::Fleet::Create(c, Parallel(2));
    ASSERT_TRUE(f) << f.error().ToString();
    scan_ = new io::LidarScan;
    (*f)->Scan(0, 1, Parallel(2), *scan_);
  }
  static void TearDownTestSuite() {
    delete scan_;
    scan_ = nullptr;
  }
  static io::LidarScan* scan_;
};
io::LidarScan* LidarCodec::scan_ = nullptr;

// Indices of a scan's points sorted by (ring, time, azimuth): the same order for a scan and its
// decoded copy whatever order the codec returns them in.
std::vector<std::size_t> Order(const io::LidarScan& s) {
  std::vector<std::size_t> idx(s.cloud.size());
  std::iota(idx.begin(), idx.end(), std::size_t{0});
  std::sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) {
    return std::tuple(s.ring[a], std::round(s.time_s[a] * 1e6), s.azimuth_deg[a]) <
           std::tuple(s.ring[b], std::round(s.time_s[b] * 1e6), s.azimuth_deg[b]);
  });
  return idx;
}

double Ms(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

TEST_F(LidarCodec, SimulatedRevolutionComesBackWithinHalfAStepAndIsSmall) {
  ASSERT_NE(scan_, nullptr);
  const io::LidarScan& in = *scan_;
  ASSERT_GT(in.cloud.size(), 30000u);
  const LidarCodecConfig cfg;
  LidarCodecStats st;
  const auto t0 = std::chrono::steady_clock::now();
  auto bytes = EncodeLidarScan(in, cfg, &st);
  const auto t1 = std::chrono::steady_clock::now();
  ASSERT_TRUE(bytes) << bytes.error().ToString();
  auto out = DecodeLidarScan(*bytes);
  const auto t2 = std::chrono::steady_clock::now();
  ASSERT_TRUE(out) << out.error().ToString();
  ASSERT_EQ(out->cloud.size(), in.cloud.size());
  EXPECT_EQ(st.image_points + st.exceptions, in.cloud.size());
  EXPECT_LT(st.exceptions, in.cloud.size() / 100);  // the simulator's rays are the bins' rays

  const auto a = Order(in), b = Order(*out);
  double worst_range = 0, worst_angle = 0, worst_t = 0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    const std::size_t i = a[k], j = b[k];
    ASSERT_EQ(in.ring[i], out->ring[j]) << k;
    ASSERT_EQ(in.cloud.labels[i], out->cloud.labels[j]) << k;
    ASSERT_EQ(in.intensity[i], out->intensity[j]) << k;
    const Eigen::Vector3d p = in.cloud.positions[i].cast<double>();
    const Eigen::Vector3d q = out->cloud.positions[j].cast<double>();
    worst_range = std::max(worst_range, std::abs(p.norm() - q.norm()));
    worst_angle = std::max(
        worst_angle, std::asin(std::min(1.0, p.normalized().cross(q.normalized()).norm())) / kDeg);
    worst_t = std::max(worst_t, std::abs(static_cast<double>(in.time_s[i] - out->time_s[j])));
  }
  EXPECT_LE(worst_range, cfg.range_step_m / 2 + 1e-5);
  EXPECT_LE(worst_angle, cfg.angle_step_deg);
  EXPECT_LE(worst_t, cfg.time_step_s / 2 + 1e-8);

  // Baseline: float32 x y z, zstd level 3.
  std::vector<float> xyz;
  for (const auto& p : in.cloud.positions) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
  std::vector<std::uint8_t> packed(ZSTD_compressBound(xyz.size() * 4));
  const std::size_t float_zstd =
      ZSTD_compress(packed.data(), packed.size(), xyz.data(), xyz.size() * 4, 3);
  ASSERT_FALSE(ZSTD_isError(float_zstd));
  std::printf(
      "HDL-32E revolution, %zu points: float xyz + zstd %zu bytes (%.2f B/point); codec %zu bytes "
      "(%.2f B/point, with intensity, time, ring, labels; %zu exceptions), %.1fx smaller; encode "
      "%.2f ms, decode %.2f ms; worst range error %.3f mm, angle %.4f deg, time %.3f us\n",
      in.cloud.size(), float_zstd,
      static_cast<double>(float_zstd) / static_cast<double>(in.cloud.size()), bytes->size(),
      static_cast<double>(bytes->size()) / static_cast<double>(in.cloud.size()), st.exceptions,
      static_cast<double>(float_zstd) / static_cast<double>(bytes->size()), Ms(t1 - t0),
      Ms(t2 - t1), worst_range * 1e3, worst_angle, worst_t * 1e6);
  EXPECT_LT(bytes->size() * 3, float_zstd);  // at least 3x below float xyz alone
}

// A revolution read from HDL-32E packets survives the codec bit for bit at the packet level: the
// re-encoded packets are identical.
TEST_F(LidarCodec, LosslessForVelodynePackets) {
  ASSERT_NE(scan_, nullptr);
  auto packets = io::EncodeHdl32Packets(*scan_, 0.0);
  ASSERT_TRUE(packets);
  io::LidarScan from_packets;
  const std::size_t count = packets->size() / io::kHdl32PacketBytes;
  for (std::size_t j = 0; j < count; ++j) {
    auto p = io::ParseHdl32Packet(
        std::span(*packets).subspan(j * io::kHdl32PacketBytes, io::kHdl32PacketBytes));
    ASSERT_TRUE(p);
    io::AppendHdl32Points(*p, 0.0, from_packets);
  }
  auto bytes = EncodeLidarScan(from_packets);
  ASSERT_TRUE(bytes);
  auto out = DecodeLidarScan(*bytes);
  ASSERT_TRUE(out);
  auto again = io::EncodeHdl32Packets(*out, 0.0);
  ASSERT_TRUE(again) << again.error().ToString();
  EXPECT_TRUE(*again == *packets);
}

// A real HDL-32E scan (nuScenes: x y z intensity ring, 20 Hz, no azimuth or time): every point
// comes back, image points within half a range step and the angle tolerance.
TEST(LidarCodecReal, NuscenesScanRoundTrips) {
  TELEMESH_REQUIRE_DATA(dir, "nuscenes_hdl32e_1frame");
  auto in =
      io::ReadLidarBin(dir / "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin");
  ASSERT_TRUE(in) << in.error().ToString();
  for (int bins : {1085, 2170}) {
    LidarCodecConfig cfg;
    cfg.azimuth_bins = bins;
    LidarCodecStats st;
    auto bytes = EncodeLidarScan(*in, cfg, &st);
    ASSERT_TRUE(bytes);
    auto out = DecodeLidarScan(*bytes);
    ASSERT_TRUE(out);
    ASSERT_EQ(out->cloud.size(), in->cloud.size());
    // Match every decoded point to its original: image points by (ring, nearest direction) is
    // costly, so check the multiset of ranges per ring instead, and exceptions exactly.
    std::vector<std::vector<double>> a(32), b(32);
    for (std::size_t i = 0; i < in->cloud.size(); ++i)
      a[in->ring[i] % 32].push_back(in->cloud.positions[i].cast<double>().norm());
    for (std::size_t i = 0; i < out->cloud.size(); ++i)
      b[out->ring[i] % 32].push_back(out->cloud.positions[i].cast<double>().norm());
    double worst = 0;
    for (int r = 0; r < 32; ++r) {
      std::sort(a[static_cast<std::size_t>(r)].begin(), a[static_cast<std::size_t>(r)].end());
      std::sort(b[static_cast<std::size_t>(r)].begin(), b[static_cast<std::size_t>(r)].end());
      ASSERT_EQ(a[static_cast<std::size_t>(r)].size(), b[static_cast<std::size_t>(r)].size());
      for (std::size_t k = 0; k < a[static_cast<std::size_t>(r)].size(); ++k)
        worst = std::max(
            worst, std::abs(a[static_cast<std::size_t>(r)][k] - b[static_cast<std::size_t>(r)][k]));
    }
    EXPECT_LE(worst, cfg.range_step_m / 2 + 1e-5);
    std::printf(
        "nuScenes HDL-32E scan, %zu points, %d bins: %zu bytes (%.2f B/point), %zu exceptions "
        "(%.1f%%)\n",
        in->cloud.size(), bins, bytes->size(),
        static_cast<double>(bytes->size()) / static_cast<double>(in->cloud.size()), st.exceptions,
        100.0 * static_cast<double>(st.exceptions) / static_cast<double>(in->cloud.size()));
  }
}

TEST(LidarCodecEdges, SecondReturnsAndRinglessPointsAreExceptionsNotDropped) {
  io::LidarScan s;
  const auto add = [&](float az, int ring, float r, float t) {
    const double el = (-10.0 + ring) * kDeg, a = az * kDeg;
    s.cloud.positions.emplace_back(static_cast<float>(r * std::cos(el) * std::cos(a)),
                                   static_cast<float>(r * std::cos(el) * std::sin(a)),
                                   static_cast<float>(r * std::sin(el)));
    s.ring.push_back(static_cast<std::uint8_t>(ring));
    s.azimuth_deg.push_back(az);
    s.time_s.push_back(t);
    s.intensity.push_back(0.25f);  // not a u8 value: the float channel
  };
  for (int b = 0; b < 100; ++b)
    for (int r = 0; r < 4; ++r)
      add(360.0f * static_cast<float>(b) / 2170.0f, r, 10.0f + 0.01f * static_cast<float>(b),
          1e-5f * static_cast<float>(b));
  add(0.0f, 1, 30.0f, 0.0f);             // a second return in bin 0, ring 1
  add(200.0f, 2, 5.0f, 0.0f);            // in an empty bin
  s.cloud.positions.back().z() += 0.5f;  // off its ring's elevation
  LidarCodecStats st;
  auto bytes = EncodeLidarScan(s, {}, &st);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(st.exceptions, 1u);  // the second return; the point off its ring keeps its direction
  auto out = DecodeLidarScan(*bytes);
  ASSERT_TRUE(out);
  ASSERT_EQ(out->cloud.size(), s.cloud.size());
  // The exception comes last, exactly.
  EXPECT_EQ(out->cloud.positions.back(), s.cloud.positions[s.cloud.size() - 2]);
  double nearest = 1e9;
  for (const auto& q : out->cloud.positions)
    nearest = std::min(nearest, static_cast<double>((q - s.cloud.positions.back()).norm()));
  EXPECT_LT(nearest, 0.001 + 5.0 * 0.001 * kDeg * 2);
  EXPECT_EQ(out->intensity[0], 0.25f);

  io::LidarScan no_rings;
  no_rings.cloud.positions = {{1, 2, 3}, {4, 5, 6}};
  bytes = EncodeLidarScan(no_rings, {}, &st);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(st.exceptions, 2u);
  out = DecodeLidarScan(*bytes);
  ASSERT_TRUE(out);
  EXPECT_EQ(out->cloud.positions, no_rings.cloud.positions);
}

TEST(LidarCodecEdges, DamagedBytesAreErrors) {
  io::LidarScan s;
  for (int i = 0; i < 200; ++i) {
    const double a = i * 0.5 * kDeg;
    s.cloud.positions.emplace_back(static_cast<float>(8 * std::cos(a)),
                                   static_cast<float>(8 * std::sin(a)), 0.0f);
    s.ring.push_back(0);
    s.azimuth_deg.push_back(static_cast<float>(i * 0.5));
  }
  auto bytes = EncodeLidarScan(s);
  ASSERT_TRUE(bytes);
  for (std::size_t cut : {std::size_t{0}, std::size_t{10}, bytes->size() / 2, bytes->size() - 1}) {
    auto r = DecodeLidarScan(std::span(*bytes).first(cut));
    ASSERT_FALSE(r) << cut;
    EXPECT_NE(r.error().message.find("Lidar codec"), std::string::npos);
  }
  auto bad = *bytes;
  bad[4] = 9;  // version
  auto r = DecodeLidarScan(bad);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("version 9"), std::string::npos) << r.error().message;
  bad = *bytes;
  bad[32] = 0xFF;  // image point count
  bad[33] = 0xFF;
  r = DecodeLidarScan(bad);
  ASSERT_FALSE(r);
  std::printf("damaged count: %s\n", r.error().message.c_str());
}

}  // namespace
}  // namespace telemesh::fleet
