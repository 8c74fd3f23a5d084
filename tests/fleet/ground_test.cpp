#include "telemesh/fleet/ground.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <vector>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fleet/georef.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/sim/fleet.hpp"
#include "telemesh/sim/random.hpp"

namespace telemesh::fleet {
namespace {

// The patch method's settings for airborne clouds (bench fleet uses the same).
GroundConfig AirborneConfig() {
  GroundConfig cfg;
  cfg.method = GroundMethod::kPatchPlanes;
  cfg.max_range_m = 0;
  cfg.patch = AirbornePatchConfig();
  return cfg;
}

// Simulated HDL-32E revolutions (with range noise and dropouts) in the segmenter's frame: world
// points by their firing-time pose, minus base_link's position at the revolution's start.
struct SimScans {
  std::vector<std::vector<Eigen::Vector3f>> points;
  std::vector<std::vector<std::uint8_t>> truth;
  std::vector<std::vector<float>> azimuth;
};

const SimScans& Scans() {
  static const SimScans scans = [] {
    SimScans s;
    Parallel pool(2);
    sim::FleetConfig cfg;
    cfg.robots = 2;
    auto fleet = sim::Fleet::Create(cfg, pool);
    EXPECT_TRUE(fleet);
    sim::Fleet& f = **fleet;
    const double dt = 1.0 / f.lidar().rate_hz;
    io::LidarScan scan;
    for (int k = 0; k < 6; ++k) {
      const int robot = k % 2;
      const std::int64_t index = 13 + 37 * k;
      f.Scan(robot, index, pool, scan);
      const double t0 = static_cast<double>(index) * dt;
      const Transform3d T0 = f.PoseAt(robot, t0);
      std::vector<Eigen::Vector3f> pts;
      ScanToWorld(scan, f.T_base_lidar(), T0, f.PoseAt(robot, t0 + dt), dt, pts);
      for (Eigen::Vector3f& p : pts) p -= T0.t.cast<float>();
      s.points.push_back(std::move(pts));
      s.truth.push_back(scan.cloud.labels);
      s.azimuth.push_back(scan.azimuth_deg);
    }
    return s;
  }();
  return scans;
}

GroundScore ScoreMethod(const GroundConfig& cfg, bool with_azimuth) {
  const SimScans& s = Scans();
  GroundSegmenter seg(cfg);
  GroundScore total;
  std::vector<std::uint8_t> labels;
  for (std::size_t k = 0; k < s.points.size(); ++k) {
    seg.Segment(s.points[k], labels,
                with_azimuth ? std::span<const float>(s.azimuth[k]) : std::span<const float>());
    const GroundScore g = ScoreGround(labels, s.truth[k]);
    total.true_pos += g.true_pos;
    total.false_pos += g.false_pos;
    total.false_neg += g.false_neg;
  }
  const double tp = static_cast<double>(total.true_pos);
  total.precision = tp / (tp + static_cast<double>(total.false_pos));
  total.recall = tp / (tp + static_cast<double>(total.false_neg));
  total.f1 = 2 * total.precision * total.recall / (total.precision + total.recall);
  return total;
}

TEST(GroundSegmenter, PatchPlanesOnSimulatedScans) {
  GroundConfig cfg;
  cfg.method = GroundMethod::kPatchPlanes;
  const GroundScore g = ScoreMethod(cfg, false);
  std::printf("patch planes: precision %.4f recall %.4f F1 %.4f\n", g.precision, g.recall, g.f1);
  EXPECT_GT(g.precision, 0.95);
  EXPECT_GT(g.recall, 0.95);
  EXPECT_GT(g.f1, 0.95);
}

TEST(GroundSegmenter, VerticalLineOnSimulatedScans) {
  GroundConfig cfg;
  cfg.method = GroundMethod::kVerticalLine;
  const GroundScore g = ScoreMethod(cfg, true);
  std::printf("vertical line: precision %.4f recall %.4f F1 %.4f\n", g.precision, g.recall, g.f1);
  EXPECT_GT(g.precision, 0.90);
  EXPECT_GT(g.recall, 0.90);
  // Without the firing azimuth the columns come from the points' directions.
  const GroundScore d = ScoreMethod(cfg, false);
  std::printf("vertical line, columns by direction: F1 %.4f\n", d.f1);
  EXPECT_GT(d.f1, 0.85);
}

// An unordered, airborne-like cloud: hilly ground sampled at random, flat-roofed buildings and a
// few low outliers; the patch method starts from the lowest patch.
TEST(GroundSegmenter, PatchPlanesOnUnorderedCloud) {
  std::vector<Eigen::Vector3f> pts;
  std::vector<std::uint8_t> truth;
  std::uint64_t h = 12345;
  auto uniform = [&h] {
    h = sim::Mix64(h + 1);
    return static_cast<float>(static_cast<double>(h >> 11) * 0x1.0p-53);
  };
  auto ground = [](float x, float y) { return 3.0f * std::sin(x / 40.0f) + 0.02f * y; };
  struct Box {
    float x0, y0, x1, y1, height;
  };
  const Box boxes[] = {{10, 10, 30, 25, 8}, {50, 60, 75, 70, 12}, {70, 10, 80, 40, 5}};
  for (int i = 0; i < 20000; ++i) {
    const float x = 100 * uniform(), y = 100 * uniform();
    float z = ground(x, y);
    std::uint8_t label = 1;
    for (const Box& b : boxes) {
      if (x >= b.x0 && x <= b.x1 && y >= b.y0 && y <= b.y1) {
        z += b.height;
        label = 2;
      }
    }
    pts.emplace_back(x, y, z + 0.03f * (uniform() - 0.5f));
    truth.push_back(label);
  }
  GroundConfig cfg;
  cfg.method = GroundMethod::kPatchPlanes;
  cfg.max_range_m = 0;
  cfg.patch.start_at_origin = false;
  cfg.patch.cell_m = 4.0f;
  GroundSegmenter seg(cfg);
  std::vector<std::uint8_t> labels;
  seg.Segment(pts, labels);
  const GroundScore g = ScoreGround(labels, truth);
  std::printf("unordered: precision %.4f recall %.4f\n", g.precision, g.recall);
  EXPECT_GT(g.precision, 0.98);
  EXPECT_GT(g.recall, 0.95);
}

// ISPRS airborne sample 31 (unordered; ground = the points also in samp31-utm-ground.pcd): the
// patch method from the lowest patch, with the airborne settings of `bench fleet`.
TEST(GroundSegmenter, PatchPlanesOnIsprsSample31) {
  TELEMESH_REQUIRE_DATA(dir, "pcl_isprs_terrain_ground");
  auto all = io::ReadPcd(dir / "samp31-utm.pcd");
  auto ground = io::ReadPcd(dir / "samp31-utm-ground.pcd");
  ASSERT_TRUE(all && ground);
  using Key = std::array<std::uint32_t, 3>;
  auto key = [](const Eigen::Vector3f& p) {
    Key k;
    std::memcpy(k.data(), p.data(), sizeof(k));
    return k;
  };
  std::vector<Key> g;
  for (const Eigen::Vector3f& p : ground->cloud.positions) g.push_back(key(p));
  std::sort(g.begin(), g.end());
  Eigen::Vector3f lo = all->cloud.positions[0];
  for (const Eigen::Vector3f& p : all->cloud.positions) lo = lo.cwiseMin(p);
  std::vector<Eigen::Vector3f> pts;
  std::vector<std::uint8_t> truth;
  for (const Eigen::Vector3f& p : all->cloud.positions) {
    pts.push_back(p - lo);
    truth.push_back(std::binary_search(g.begin(), g.end(), key(p)) ? 1 : 0);
  }
  GroundSegmenter seg(AirborneConfig());
  std::vector<std::uint8_t> labels;
  seg.Segment(pts, labels);
  const GroundScore s = ScoreGround(labels, truth);
  std::printf("samp31: precision %.4f recall %.4f F1 %.4f\n", s.precision, s.recall, s.f1);
  EXPECT_GT(s.precision, 0.95);
  EXPECT_GT(s.recall, 0.8);
}

TEST(GroundScore, CountsAgainstTruth) {
  const std::vector<std::uint8_t> predicted = {1, 1, 0, 0, 1}, truth = {1, 2, 1, 3, 1};
  const GroundScore g = ScoreGround(predicted, truth);
  EXPECT_EQ(g.true_pos, 2u);
  EXPECT_EQ(g.false_pos, 1u);
  EXPECT_EQ(g.false_neg, 1u);
  EXPECT_NEAR(g.precision, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(g.f1, 2.0 / 3.0, 1e-12);
}

}  // namespace
}  // namespace telemesh::fleet
