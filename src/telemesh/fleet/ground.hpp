// Ground segmentation of Lidar scans: per-point labels (1 ground, 0 not) by seed 003's
// vertical-line method (Algorithm 1) or by a plane-per-patch method that also takes unordered
// clouds (airborne scans). docs/fleet.md, "Ground segmentation".
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

namespace telemesh::fleet {

inline constexpr std::uint8_t kGroundLabel = 1, kNonGroundLabel = 0;

enum class GroundMethod : std::uint8_t {
  kVerticalLine,  // seed 003 Algorithm 1: needs a sensor at the origin (Lidar scans)
  kPatchPlanes,   // square patches, a plane each, grown region-wise: any cloud with z up
};

// Seed 003 Algorithm 1: each vertical line (one azimuth column, points by horizontal distance)
// is walked outward; a start-ground point opens a ground run, a threshold point closes it.
struct VerticalLineConfig {
  int columns = 2170;            // azimuth columns per revolution (the HDL-32E's firing steps)
  float start_height_m = 0.15f;  // start-ground point: within this of the last ground height...
  float max_slope_deg = 12.0f;   // ...plus this slope over the distance since that point
  float step_noise_m = 0.06f;    // threshold point: rise above slope * distance + this
};

// Patches of cell_m x cell_m; per patch a plane z = a x + b y + c fitted to the points near its
// lowest ones and refitted to its inliers; patches are accepted outward from a start patch where
// their planes meet their accepted neighbours' within max_edge_step_m (region-wise).
struct PatchPlanesConfig {
  float cell_m = 2.0f;
  float seed_band_m = 0.3f;        // seeds: points up to this above the patch's low height
  float fit_band_m = 0.12f;        // refits use points within this of the plane
  float ground_band_m = 0.2f;      // ground: up to this above the plane...
  float below_m = 0.6f;            // ...and up to this below it
  float min_normal_z = 0.87f;      // uprightness: slopes up to ~30 degrees
  float max_edge_step_m = 0.4f;    // neighbouring planes agree within this at their common edge
  float max_slope_change = 0.25f;  // |d slope| (dz/dx + dz/dy) between neighbours
  int iterations = 2;
  int empty_gap_cells = 4;  // the region crosses up to this many empty patches in a row
  // true: start from patches within start_radius_m of the origin whose plane is within
  // start_height_m of ground_z_m (a robot's scan); false: from the lowest patch (airborne).
  bool start_at_origin = true;
  float start_radius_m = 8.0f;
  float start_height_m = 0.5f;
  int min_start_points = 8;
};

struct GroundConfig {
  GroundMethod method = GroundMethod::kPatchPlanes;
  float ground_z_m = 0.0f;     // expected ground height at the origin (base_link on the ground)
  float max_range_m = 120.0f;  // horizontal; farther points are non-ground (0: no limit)
  VerticalLineConfig vertical_line;
  PatchPlanesConfig patch;
};

// Patch settings for airborne clouds (no sensor at the origin, about 1 point per square metre):
// larger patches whose planes may differ more at a shared edge, grown from the lowest patch.
PatchPlanesConfig AirbornePatchConfig();

// Input frame: z up along gravity, in metres; for Lidar scans the origin is base_link at the
// revolution's start (the robot on the ground, so ground is near z = ground_z_m there), e.g. the
// world points of ScanToWorld minus T_world_base.t. kVerticalLine groups points into columns by
// `azimuth_deg` (the firing azimuth) when given, else by their direction from the origin.
// Thread-safety: one Segment at a time per object; buffers are reused (no allocation once warm).
class GroundSegmenter {
 public:
  explicit GroundSegmenter(const GroundConfig& config = {}) : config_(config) {}
  const GroundConfig& config() const { return config_; }
  // kPatchPlanes: patches holding points, and those of them accepted as ground, in the last call.
  std::size_t occupied_patches() const { return occupied_; }
  std::size_t accepted_patches() const { return accepted_; }
  // labels: one per point, kGroundLabel or kNonGroundLabel.
  void Segment(std::span<const Eigen::Vector3f> points, std::vector<std::uint8_t>& labels,
               std::span<const float> azimuth_deg = {});

 private:
  void VerticalLine(std::span<const Eigen::Vector3f> points, std::span<const float> azimuth_deg,
                    std::vector<std::uint8_t>& labels);
  void PatchPlanes(std::span<const Eigen::Vector3f> points, std::vector<std::uint8_t>& labels);

  struct Patch {
    float a = 0, b = 0, c = 0;  // plane z = a x + b y + c (cell-local x, y from the cell centre)
    float low = 0;              // low height
    std::int32_t inliers = 0;
    std::uint8_t state = 0;  // bit 0 fitted, bit 1 accepted, bit 2 queued/visited
    std::uint8_t gap = 0;    // empty patches crossed to reach it
  };
  GroundConfig config_;
  std::vector<std::int32_t> key_, offset_, order_, queue_;
  std::vector<float> range_;
  std::vector<Patch> patches_;
  std::size_t occupied_ = 0, accepted_ = 0;
};

// Precision, recall and F1 of `predicted` ground labels against `truth` (truth_ground = ground).
struct GroundScore {
  std::size_t true_pos = 0, false_pos = 0, false_neg = 0, points = 0;
  double precision = 0, recall = 0, f1 = 0;
};
GroundScore ScoreGround(std::span<const std::uint8_t> predicted,
                        std::span<const std::uint8_t> truth, std::uint8_t truth_ground = 1);

}  // namespace telemesh::fleet
