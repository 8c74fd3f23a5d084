// System benchmark suites behind `telemesh bench SUITE`: each runs telemesh (and, with peers,
// Open3D and PCL) on the same input and fills a BenchReport. They never print: what they have to
// say goes through the context's callbacks, and the caller decides where it shows.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "telemesh/core/error.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/harness/report.hpp"

namespace telemesh::harness {

struct SuiteOptions {
  bool quick = false;    // fits in a minute, for CI
  bool peers = false;    // also run Open3D / PCL (installed by scripts/setup --peers)
  int repetitions = 0;   // 0 = the suite's default
  std::string data_dir;  // ../shared/data or $TELEMESH_DATA
  // The source tree, for the peer runners in bench/peers/.
  std::string source_dir;
  // The PCL peer's executable (telemesh_pcl_mesh); empty or missing: the PCL peer is skipped.
  std::string pcl_peer;
};

enum class LogLevel : std::uint8_t { kInfo, kWarn };

// What a suite runs with. The callbacks are called from the suite's thread, a few times per case
// (not in a hot loop); either may be empty.
struct SuiteContext {
  SuiteOptions options;
  const Parallel& pool;
  std::function<void(LogLevel, const std::string&)> log;
  // Work done of `total` steps under `label`; done == total closes that label's progress.
  std::function<void(const std::string& label, std::int64_t done, std::int64_t total)> progress;

  void Info(const std::string& message) const {
    if (log) log(LogLevel::kInfo, message);
  }
  void Warn(const std::string& message) const {
    if (log) log(LogLevel::kWarn, message);
  }
  void Progress(const std::string& label, std::int64_t done, std::int64_t total) const {
    if (progress) progress(label, done, total);
  }
};

// `bench sim`: the studio's render speed per sensor profile, the HDL-32E, the fleet's real time.
Status RunSimSuite(const SuiteContext& context, BenchReport& report);
// `bench fusion`: TSDF integration and mesh extraction on 7-Scenes redkitchen (scored against a
// reference fusion by telemesh and, with peers, by Open3D) and on the simulated room (scored
// against its exact surface), for telemesh and, with peers, Open3D's volumes (docs/benchmarks.md).
Status RunFusionSuite(const SuiteContext& context, BenchReport& report);
// `bench telepresence`: the capture pipeline on the studio for every surface method and on the
// real person, the textured whole frame, the texture modes from held-out views and the rig
// calibration; with peers, Open3D and PCL on the depth the pipeline fused (docs/telepresence.md).
Status RunTelepresenceSuite(const SuiteContext& context, BenchReport& report);
// `bench codec`: bytes, quality and codec time of a mesh frame per stream tier (studio and real
// person) and per geometry backend, beside the seeds' baselines and the libraries' defaults.
Status RunCodecSuite(const SuiteContext& context, BenchReport& report);
// `bench stream`: the sender's budget (capture, texture, encode of two Kinect v2 at 30 fps), the
// latency from capture to decoded at a loopback viewer, and fan-out to many viewers through an
// in-process relay on 127.0.0.1.
Status RunStreamSuite(const SuiteContext& context, BenchReport& report);
// `bench scan`: room scanning with one moving RGB-D camera (pipeline::ScanPipeline): tracking on
// 7-Scenes and the simulated room, integration and meshing of the map, the map's accuracy against
// the room's exact surface; with peers, Open3D's odometry and volumes (docs/benchmarks.md).
Status RunScanSuite(const SuiteContext& context, BenchReport& report);
// `bench fleet`: ground segmentation per HDL-32E scan of the fleet simulator (both methods, one
// thread) scored on the simulator's labels, the patch method on the ISPRS airborne samples; with
// peers, PCL's ProgressiveMorphologicalFilter on the same clouds.
Status RunFleetSuite(const SuiteContext& context, BenchReport& report);

}  // namespace telemesh::harness
