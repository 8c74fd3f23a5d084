// Spinning Lidar of the robots: the Velodyne HDL-32E (32 beams, 10 Hz, ~69,440 points per
// revolution), cast against the scene with a BVH (docs/simulator.md says why), with range noise,
// dropouts and motion during the sweep.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/bvh.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/io/lidar.hpp"
#include "telemesh/sim/scene.hpp"

namespace telemesh::sim {

struct LidarModel {
  std::string name = "hdl-32e";
  // Beam elevations in degrees by ring (ring 0 lowest), and the order the lasers fire in within a
  // cycle.
  std::vector<float> elevation_deg;
  std::vector<std::uint8_t> fire_order;  // ring of the k-th laser fired in a cycle
  double rate_hz = 10.0;                 // revolutions per second
  int azimuth_steps = 2170;              // firing cycles per revolution
  double cycle_s = 46.08e-6;             // one firing cycle (all 32 lasers)
  double laser_gap_s = 1.152e-6;         // between two lasers of a cycle
  float min_range_m = 1.0f;
  float max_range_m = 100.0f;
  float range_sigma_m = 0.02f;  // Gaussian range noise, one sigma
  float dropout = 0.01f;        // probability that a return is lost at random
  float detect_reflectance =
      0.02f;  // returns need albedo * |cos incidence| * (max_range / r)^2 above this
};

// "hdl-32e"; kInvalidArgument naming the choices otherwise.
Expected<LidarModel> LidarModelByName(std::string_view name);

// Per-point ground truth of a scan (aligned with the scan's points).
struct LidarTruth {
  std::vector<std::uint32_t> triangle;  // hit triangle in the scene
  std::vector<float> range_m;           // exact range before noise
};

struct LidarNoise {
  bool range = true;     // Gaussian range noise
  bool dropouts = true;  // random and low-reflectance dropouts
};

// Casts one revolution. `T_world_lidar` has one pose per azimuth step (the sensor's pose when that
// cycle fires: motion during the sweep); each point is stored in the lidar frame of its own firing
// time, with `time_s` relative to the revolution's start, ring, azimuth (degrees, counter-clockwise
// from +x, increasing through the sweep), intensity (0-255 reflectivity) and the hit triangle's
// label in cloud.labels. Points without return are left out. Random draws are a function of
// `noise_key` and (step, ring): the output is independent of thread count. `out` keeps its
// allocations.
void CastRevolution(const LidarModel& model, const SceneGeometry& scene, const TriangleBvh& bvh,
                    std::span<const Transform3d> T_world_lidar, const LidarNoise& noise,
                    std::uint64_t noise_key, const Parallel& pool, io::LidarScan& out,
                    LidarTruth* truth = nullptr);

}  // namespace telemesh::sim
