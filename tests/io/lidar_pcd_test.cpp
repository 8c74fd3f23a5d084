// Organized Lidar PCDs (one row per beam, as Ouster and Velodyne drivers publish them) read as
// Lidar scans, not as pinhole depth grids; the real scans in the shared data read as before.
#include <cmath>
#include <cstring>
#include <numbers>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/info.hpp"
#include "telemesh/io/lidar.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr int kRows = 128, kCols = 1024;

// An Ouster-style organized cloud: row 0 is the top beam (+22.5 degrees), `t` in nanoseconds
// (uint32), `ring` = row (uint16); every 7th point has no return (zeros) and every 11th is NaN.
std::vector<std::uint8_t> OusterLikePcd(bool with_ring, std::size_t* returns) {
  std::string header = fmt::format(
      "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity t{}\nSIZE 4 4 4 4 4{}\nTYPE F F F F U{}\n"
      "COUNT 1 1 1 1 1{}\nWIDTH {}\nHEIGHT {}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA binary\n",
      with_ring ? " ring" : "", with_ring ? " 2" : "", with_ring ? " U" : "", with_ring ? " 1" : "",
      kCols, kRows, kRows * kCols);
  std::vector<std::uint8_t> out(header.begin(), header.end());
  *returns = 0;
  for (int row = 0; row < kRows; ++row) {
    for (int col = 0; col < kCols; ++col) {
      const std::size_t i = static_cast<std::size_t>(row * kCols + col);
      const double el = (22.5 - 45.0 * row / (kRows - 1)) * kDeg;
      const double az = 360.0 * col / kCols * kDeg;
      const double r = 8.0 + 4.0 * std::sin(3 * az);
      float p[4] = {static_cast<float>(r * std::cos(el) * std::cos(az)),
                    static_cast<float>(r * std::cos(el) * std::sin(az)),
                    static_cast<float>(r * std::sin(el)), static_cast<float>(row)};
      if (i % 7 == 0)
        p[0] = p[1] = p[2] = 0.0f;
      else if (i % 11 == 0)
        p[0] = p[1] = p[2] = std::nanf("");
      else
        ++*returns;
      const std::uint32_t t_ns = static_cast<std::uint32_t>(col) * 97656u;
      const auto ring = static_cast<std::uint16_t>(row);
      const auto* b = reinterpret_cast<const std::uint8_t*>(p);
      out.insert(out.end(), b, b + 16);
      b = reinterpret_cast<const std::uint8_t*>(&t_ns);
      out.insert(out.end(), b, b + 4);
      if (with_ring) {
        b = reinterpret_cast<const std::uint8_t*>(&ring);
        out.insert(out.end(), b, b + 2);
      }
    }
  }
  return out;
}

TEST(LidarPcd, OrganizedOusterScanIsALidarScanNotADepthGrid) {
  testing::ScratchDir dir;
  for (bool with_ring : {true, false}) {
    SCOPED_TRACE(with_ring ? "ring field" : "no ring field");
    std::size_t returns = 0;
    const auto path = dir.path() / (with_ring ? "os128.pcd" : "os128_noring.pcd");
    ASSERT_TRUE(WriteFileAtomic(path, OusterLikePcd(with_ring, &returns)));
    auto pcd = ReadPcd(path);
    ASSERT_TRUE(pcd) << pcd.error().message;
    EXPECT_TRUE(IsLidarPcd(*pcd));
    auto scan = ReadLidarPcd(path);
    ASSERT_TRUE(scan) << scan.error().message;
    ASSERT_EQ(scan->cloud.size(), returns);
    ASSERT_EQ(scan->ring.size(), returns);
    ASSERT_EQ(scan->time_s.size(), returns);
    // Ring 0 is the lowest beam: row 127 of the file. Point 1 is row 0, column 1.
    EXPECT_EQ(scan->ring[0], 127);
    EXPECT_GT(scan->cloud.positions[0].z(), 0.0f);
    EXPECT_NEAR(scan->time_s[0], 97656e-9, 1e-9);  // Ouster's nanoseconds as seconds
    for (std::size_t i = 0; i < scan->cloud.size(); ++i) {
      const Eigen::Vector3f& p = scan->cloud.positions[i];
      ASSERT_TRUE(p.allFinite());
      const double el = std::asin(p.z() / p.norm()) / kDeg;
      ASSERT_NEAR(el, -22.5 + 45.0 * scan->ring[i] / (kRows - 1), 1e-3) << i;
    }
    auto info = DescribePath(path);
    ASSERT_TRUE(info) << info.error().message;
    EXPECT_EQ(info->kind, "lidar_scan");
    EXPECT_EQ(info->finite_points, static_cast<std::int64_t>(returns));
    ASSERT_FALSE(info->notes.empty());
    EXPECT_NE(info->notes[0].find("128 rings x 1024 azimuth steps"), std::string::npos)
        << info->notes[0];
    auto src = OpenSource(path);
    ASSERT_FALSE(src);
    EXPECT_NE(src.error().message.find("a Lidar scan"), std::string::npos) << src.error().message;
    EXPECT_EQ(src.error().message.find("focal"), std::string::npos) << src.error().message;
  }
}

TEST(LidarPcd, RealScansReadAsBefore) {
  TELEMESH_REQUIRE_DATA(hdl, "hdl32e_scan_pair_fastgicp");
  auto info = DescribePath(hdl / "251370668.pcd");
  ASSERT_TRUE(info) << info.error().message;
  EXPECT_EQ(info->kind, "point_cloud");
  EXPECT_EQ(info->points, 69088);
  TELEMESH_REQUIRE_DATA(nus, "nuscenes_hdl32e_1frame");
  auto bin =
      DescribePath(nus / "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin");
  ASSERT_TRUE(bin) << bin.error().message;
  EXPECT_EQ(bin->kind, "lidar_scan");
  EXPECT_EQ(bin->format, "nuscenes-bin");
  EXPECT_EQ(bin->points, 693760 / 20);
  // A camera's organized cloud stays a depth grid.
  TELEMESH_REQUIRE_DATA(scenes, "pcl_organized_scenes");
  auto office = ReadPcd(scenes / "office1.pcd");
  ASSERT_TRUE(office);
  EXPECT_FALSE(IsLidarPcd(*office));
  auto milk = ReadPcd(scenes / "milk_cartoon_all_small_clorox.pcd");
  ASSERT_TRUE(milk);
  EXPECT_FALSE(IsLidarPcd(*milk));
}

TEST(LidarPcd, OwnLidarPcdKeepsRingAzimuthAndTime) {
  LidarScan s;
  for (int i = 0; i < 64; ++i) {
    s.cloud.positions.emplace_back(static_cast<float>(i), 1.0f, -0.5f);
    s.ring.push_back(static_cast<std::uint8_t>(i % 32));
    s.azimuth_deg.push_back(static_cast<float>(i) * 0.5f);
    s.time_s.push_back(static_cast<float>(i) * 1e-5f);
    s.intensity.push_back(static_cast<float>(i));
  }
  auto bytes = EncodeLidarPcd(s);
  ASSERT_TRUE(bytes);
  auto pcd = DecodePcd(*bytes);
  ASSERT_TRUE(pcd);
  EXPECT_TRUE(IsLidarPcd(*pcd));
  const LidarScan back = LidarScanFromPcd(*pcd);
  EXPECT_EQ(back.ring, s.ring);
  EXPECT_EQ(back.azimuth_deg, s.azimuth_deg);
  EXPECT_EQ(back.time_s, s.time_s);
  EXPECT_EQ(back.intensity, s.intensity);
}

}  // namespace
}  // namespace telemesh::io
