#include "telemesh/io/velodyne.hpp"

#include <cmath>
#include <cstdio>
#include <numbers>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/sim/fleet.hpp"

namespace telemesh::io {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

void Put16(std::vector<std::uint8_t>& b, std::size_t at, unsigned v) {
  b[at] = static_cast<std::uint8_t>(v & 0xFF);
  b[at + 1] = static_cast<std::uint8_t>(v >> 8);
}

// A packet written byte by byte from the manual's layout, not by the encoder.
std::vector<std::uint8_t> HandBuiltPacket() {
  std::vector<std::uint8_t> b(1206, 0);
  for (std::size_t blk = 0; blk < 12; ++blk) {
    Put16(b, blk * 100, 0xEEFF);
    Put16(b, blk * 100 + 2, 9000 + static_cast<unsigned>(blk) * 17);
  }
  Put16(b, 4 + 0 * 3, 5000);  // block 0, laser 0 (-30.67 deg): 10 m
  b[4 + 0 * 3 + 2] = 7;
  Put16(b, 4 + 31 * 3, 1000);  // block 0, laser 31 (+10.67 deg): 2 m
  b[4 + 31 * 3 + 2] = 200;
  Put16(b, 100 + 2, 0);              // block 1 at azimuth 0
  Put16(b, 100 + 4 + 15 * 3, 2500);  // laser 15 (0 deg): 5 m
  const std::uint32_t ts = 123456;
  b[1200] = ts & 0xFF;
  b[1201] = (ts >> 8) & 0xFF;
  b[1202] = (ts >> 16) & 0xFF;
  b[1203] = 0;
  b[1204] = 0x37;
  b[1205] = 0x21;
  return b;
}

TEST(Hdl32Packet, HandBuiltPacketDecodesToKnownPoints) {
  const auto bytes = HandBuiltPacket();
  auto p = ParseHdl32Packet(bytes);
  ASSERT_TRUE(p) << p.error().ToString();
  EXPECT_EQ(p->timestamp_us, 123456u);
  LidarScan s;
  AppendHdl32Points(*p, 123456.0, s);
  ASSERT_EQ(s.cloud.size(), 3u);
  // Packet azimuth 90 degrees clockwise = 270 counter-clockwise: the -y side.
  const double c0 = std::cos(-30.67 * kDeg), c31 = std::cos(10.67 * kDeg);
  EXPECT_NEAR(s.cloud.positions[0].x(), 0.0, 1e-5);
  EXPECT_NEAR(s.cloud.positions[0].y(), -10.0 * c0, 1e-5);
  EXPECT_NEAR(s.cloud.positions[0].z(), 10.0 * std::sin(-30.67 * kDeg), 1e-5);
  EXPECT_EQ(s.ring[0], 0);
  EXPECT_FLOAT_EQ(s.azimuth_deg[0], 270.0f);
  EXPECT_FLOAT_EQ(s.intensity[0], 7.0f);
  EXPECT_NEAR(s.time_s[0], 0.0, 1e-9);
  EXPECT_NEAR(s.cloud.positions[1].y(), -2.0 * c31, 1e-5);
  EXPECT_NEAR(s.cloud.positions[1].z(), 2.0 * std::sin(10.67 * kDeg), 1e-5);
  EXPECT_EQ(s.ring[1], 31);
  EXPECT_NEAR(s.time_s[1], 31 * 1.152e-6, 1e-9);
  EXPECT_NEAR(s.cloud.positions[2].x(), 5.0, 1e-5);
  EXPECT_NEAR(s.cloud.positions[2].y(), 0.0, 1e-5);
  EXPECT_NEAR(s.cloud.positions[2].z(), 0.0, 1e-5);
  EXPECT_EQ(s.ring[2], 23);  // laser 15 is the 24th beam from the bottom
  EXPECT_FLOAT_EQ(s.azimuth_deg[2], 0.0f);
  EXPECT_NEAR(s.time_s[2], 46.08e-6 + 15 * 1.152e-6, 1e-9);
  // Rings and laser ids are inverse, and the elevation table ascends by ring.
  for (int r = 0; r < 32; ++r) {
    EXPECT_EQ(Hdl32RingOfLaser(Hdl32LaserOfRing(r)), r);
    if (r > 0) {
      EXPECT_GT(Hdl32LaserElevationsDeg()[static_cast<std::size_t>(Hdl32LaserOfRing(r))],
                Hdl32LaserElevationsDeg()[static_cast<std::size_t>(Hdl32LaserOfRing(r - 1))]);
    }
  }
}

TEST(Hdl32Packet, BadFlagAndSizeAreNamed) {
  auto bytes = HandBuiltPacket();
  Put16(bytes, 300, 0xDDFF);
  auto p = ParseHdl32Packet(bytes);
  ASSERT_FALSE(p);
  EXPECT_NE(p.error().message.find("block 3 flag 0xDDFF is not 0xEEFF"), std::string::npos)
      << p.error().message;
  bytes.resize(1000);
  p = ParseHdl32Packet(bytes);
  ASSERT_FALSE(p);
  EXPECT_NE(p.error().message.find("1000 bytes"), std::string::npos) << p.error().message;
}

class Hdl32Pcap : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    sim::FleetConfig c;
    c.robots = 1;
    c.seconds = 1;
    auto f = sim::Fleet::Create(c, Parallel(2));
    ASSERT_TRUE(f) << f.error().ToString();
    scans_ = new std::vector<LidarScan>(2);
    for (int k = 0; k < 2; ++k)
      (*f)->Scan(0, k, Parallel(2), (*scans_)[static_cast<std::size_t>(k)]);
  }
  static void TearDownTestSuite() {
    delete scans_;
    scans_ = nullptr;
  }
  static std::vector<LidarScan>* scans_;
};
std::vector<LidarScan>* Hdl32Pcap::scans_ = nullptr;

TEST_F(Hdl32Pcap, SimulatedRevolutionsSurviveThePcapRoundTrip) {
  ASSERT_NE(scans_, nullptr);
  testing::ScratchDir dir;
  const auto path = dir.path() / "robot0.pcap";
  Hdl32PcapWriter w;
  ASSERT_TRUE(w.Open(path));
  std::size_t dropped[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    Hdl32EncodeStats st;
    const auto& scan = (*scans_)[static_cast<std::size_t>(k)];
    ASSERT_TRUE(w.WriteRevolution(scan, 1.7e9 + 0.1 * k, &st));
    EXPECT_EQ(st.duplicates, 0u);
    dropped[k] = st.beyond_range;
    EXPECT_EQ(st.points + st.beyond_range, scan.cloud.size());
  }
  ASSERT_TRUE(w.Close());

  Hdl32PcapReader r;
  ASSERT_TRUE(r.Open(path));
  LidarScan got;
  for (int k = 0; k < 2; ++k) {
    const LidarScan& want = (*scans_)[static_cast<std::size_t>(k)];
    auto more = r.Next(got);
    ASSERT_TRUE(more) << more.error().ToString();
    ASSERT_TRUE(*more);
    ASSERT_EQ(got.cloud.size(), want.cloud.size() - dropped[k]);
    ASSERT_EQ(dropped[k], 0u);  // the simulator's 100 m range fits the packet's 131 m
    ASSERT_GT(got.cloud.size(), 30000u);
    double worst_range = 0, worst_az = 0, worst_t = 0, worst_pos = 0;
    for (std::size_t i = 0; i < got.cloud.size(); ++i) {
      ASSERT_EQ(got.ring[i], want.ring[i]) << "point " << i;
      const double rw = want.cloud.positions[i].norm(), rg = got.cloud.positions[i].norm();
      worst_range = std::max(worst_range, std::abs(rw - rg));
      double da = std::abs(got.azimuth_deg[i] - want.azimuth_deg[i]);
      da = std::min(da, 360.0 - da);
      worst_az = std::max(worst_az, da);
      worst_t = std::max(worst_t, std::abs(static_cast<double>(got.time_s[i] - want.time_s[i])));
      // Range step, azimuth step and the manual's elevations against the simulator's
      // evenly spaced ones (within 0.006 degree).
      const double tol = 0.0011 + rw * (0.005 + 0.006) * kDeg;
      const double dp = (got.cloud.positions[i] - want.cloud.positions[i]).norm();
      worst_pos = std::max(worst_pos, dp / tol);
      EXPECT_EQ(got.intensity[i], want.intensity[i]);
    }
    EXPECT_LE(worst_range, 0.001 + 1e-5);  // half the 2 mm step
    EXPECT_LE(worst_az, 0.005 + 1e-4);     // half the 0.01 degree step
    EXPECT_LE(worst_t, 1.5e-6);            // the timestamp's microsecond
    EXPECT_LE(worst_pos, 1.0);
  }
  auto end = r.Next(got);
  ASSERT_TRUE(end);
  EXPECT_FALSE(*end);
  EXPECT_EQ(r.skipped_packets(), 0);
  EXPECT_GT(r.packets(), 2 * 2170 / 12);
}

TEST_F(Hdl32Pcap, OtherPortsAreSkippedAndCounted) {
  ASSERT_NE(scans_, nullptr);
  testing::ScratchDir dir;
  const auto path = dir.path() / "other.pcap";
  Hdl32PcapWriter w;
  ASSERT_TRUE(w.Open(path, {.port = 2369}));
  ASSERT_TRUE(w.WriteRevolution((*scans_)[0], 100.0));
  ASSERT_TRUE(w.Close());
  Hdl32PcapReader r;
  ASSERT_TRUE(r.Open(path));
  LidarScan got;
  auto more = r.Next(got);
  ASSERT_TRUE(more);
  EXPECT_FALSE(*more);
  EXPECT_GT(r.skipped_packets(), 100);
  EXPECT_EQ(r.skipped_packets(), r.packets());
}

TEST_F(Hdl32Pcap, TruncatedCaptureAndBadFlagGiveClearErrors) {
  ASSERT_NE(scans_, nullptr);
  testing::ScratchDir dir;
  const auto path = dir.path() / "cut.pcap";
  Hdl32PcapWriter w;
  ASSERT_TRUE(w.Open(path));
  ASSERT_TRUE(w.WriteRevolution((*scans_)[0], 100.0));
  ASSERT_TRUE(w.Close());
  auto bytes = ReadFileBytes(path);
  ASSERT_TRUE(bytes);

  // Cut in the middle of packet 5's record.
  const std::size_t record = 16 + 14 + 20 + 8 + 1206;
  std::vector<std::uint8_t> cut(bytes->begin(), bytes->begin() + 24 + 5 * record + 600);
  Hdl32PcapReader r;
  ASSERT_TRUE(r.OpenMemory(cut, "cut.pcap"));
  LidarScan got;
  auto more = r.Next(got);
  ASSERT_FALSE(more);
  EXPECT_NE(more.error().message.find("cut.pcap: packet 5: "), std::string::npos)
      << more.error().message;
  std::printf("truncated capture: %s\n", more.error().message.c_str());

  // Block 3's flag of packet 2 overwritten.
  std::vector<std::uint8_t> bad = *bytes;
  const std::size_t at = 24 + 2 * record + 16 + 42 + 300;
  bad[at] = 0x12;
  bad[at + 1] = 0x34;
  Hdl32PcapReader r2;
  ASSERT_TRUE(r2.OpenMemory(bad, "bad.pcap"));
  more = r2.Next(got);
  ASSERT_FALSE(more);
  EXPECT_NE(more.error().message.find("bad.pcap: packet 2: HDL-32E packet: block 3 flag 0x3412"),
            std::string::npos)
      << more.error().message;

  // Not a pcap at all, and a file header cut short.
  Hdl32PcapReader r3;
  const std::vector<std::uint8_t> header(bytes->begin(), bytes->begin() + 10);
  const Status st = r3.OpenMemory(header, "short.pcap");
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("short.pcap"), std::string::npos) << st.error().message;
  const Status missing = r3.Open(dir.path() / "missing.pcap");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("missing.pcap"), std::string::npos);
}

}  // namespace
}  // namespace telemesh::io
