// The whole fleet in one process (`telemesh fleet run`): robots, segmentation and reconstruction
// workers on threads, sharing an in-process broker (or Redis) and a map store (a SQLite file, or
// Redis), through the same RobotClient and Worker code as the cluster's processes.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/fleet/workers.hpp"

namespace telemesh::fleet {

struct FleetRunConfig {
  // One robot source URI per robot (e.g. sim://fleet?robots=3&robot=K for K = 0..2).
  std::vector<std::string> sources;
  RobotSourceOptions source_options;  // robot is taken from each URI
  std::string broker;                 // empty: in-process queues; else redis://...
  std::string store;                  // a SQLite file or redis://...
  int segment_workers = 1, reconstruct_workers = 1;
  double seconds = 0;  // stop the robots after this much wall time (0: at the sources' end)
  RobotClientConfig robot;
  WorkerConfig worker;  // role and consumer are set per worker
  // Called about once a second from the calling thread.
  std::function<void(const std::string& line)> progress;
};

struct FleetRunStats {
  double wall_s = 0;
  std::vector<RobotClientStats> robots;
  WorkerStats segment, reconstruct;  // summed over the workers of each role
  std::uint64_t max_lag = 0;         // the largest backlog seen (entries, both groups)
  std::uint64_t final_lag = 0;       // at the end (0: every scan processed)
  std::uint64_t nodes = 0;           // in the store at the end
};

// Runs until every robot's source ended (or `seconds` passed) and the workers have drained
// both streams (at most 60 s more). `pool` serves the robot sources.
Expected<FleetRunStats> RunFleet(const FleetRunConfig& config, const Parallel& pool);

}  // namespace telemesh::fleet
