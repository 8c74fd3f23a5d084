// Robot sources: what a robot client reads, one RobotFrame per Lidar revolution (docs/fleet.md,
// "Robot sources"). Live simulated robots (sim://terrain, sim://fleet), fleet logs written by
// `telemesh simulate fleet`, and KITTI-style folders of Velodyne scans with a pose file.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fleet/types.hpp"

namespace telemesh::fleet {

// Settings of OpenRobotSource that the URI may also carry (`?robot=2&pace=0&frames=100`); a value
// set here wins over the URI's.
struct RobotSourceOptions {
  int robot = -1;            // which robot of a fleet (sim or log); -1: the URI's, else 0
  int pace = -1;             // 1: a frame is returned when its time has come; 0: at once; -1: URI
                             // (default 1 for every source)
  std::int64_t frames = -1;  // stop after this many frames; -1: the URI's, else the source's end
  std::string poses;         // KITTI folders: KITTI 3x4 poses or a TUM trajectory (URI `poses=`)
  std::string calib;         // KITTI folders: calib.txt with P2 and Tr for image_02 (URI `calib=`)
  double rate_hz = 0;        // KITTI folders: scan rate when there is no times.txt; 0: 10 Hz
};

// Thread-safety: one caller at a time.
class RobotSource {
 public:
  virtual ~RobotSource() = default;
  // Fills `out` with the next revolution (its buffers are reused); false at the end.
  virtual Expected<bool> Next(RobotFrame& out) = 0;
  virtual std::uint32_t robot() const = 0;
  virtual double rate_hz() const = 0;  // revolutions per second
  virtual std::string Describe() const = 0;
};

// Opens, by the URI:
// - `sim://terrain?robot=K` or `sim://fleet?robots=N&robot=K`, keys robots, robot, seed, seconds,
//   speed, camera_hz, camera_noise (0/1), pace, frames: robot K of sim::Fleet, live. The pose is
//   the simulated IMU-GPS solution (GPS fix with its noise, INS attitude), not the ground truth.
// - a fleet log folder `DIR/robot_K`, or `DIR` with robot=K (URI `DIR?robot=K` or the option).
// - a KITTI folder with `velodyne/*.bin`, poses from `poses=FILE`, images from `image_02/` when
//   `calib=FILE` is given.
// `pool` is borrowed and must outlive the source. Errors name the file, key or value.
Expected<std::unique_ptr<RobotSource>> OpenRobotSource(std::string_view uri,
                                                       const RobotSourceOptions& options,
                                                       const Parallel& pool);

}  // namespace telemesh::fleet
