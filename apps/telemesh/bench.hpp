// `telemesh bench SUITE`: the suites and the report live in the harness stage
// (src/telemesh/harness/); this is what the suites still built in apps/ (bench_fusion.cpp) use.
#pragma once

#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/harness/suite.hpp"

namespace telemesh::app {

using BenchOptions = harness::SuiteOptions;
using harness::BenchRecord;
using harness::BenchReport;
using harness::PeakRssMb;
using harness::RunCapture;
using harness::SampleStats;
using harness::Summarize;

// The source tree this binary was built from (for the peer runners in bench/peers/).
std::string SourceDir();

// `bench fusion` (bench_fusion.cpp). Returns an exit code.
int RunBenchFusion(const BenchOptions& options, BenchReport& report);

// The fusion suite's parts shared by its cases (bench_fusion.cpp).
struct FusionFrames {
  std::vector<DepthImage> depth;
  std::vector<Transform3d> T_world_cam;
  std::vector<std::string> depth_paths;  // the same depth as 16-bit PNGs, for the peers
  PinholeIntrinsics intrinsics;
};
// A surface to score reconstructions against: accuracy and precision from samples of the
// prediction to `surface`, completeness and recall from samples of `seen` (the part of `surface`
// some camera saw, or `surface` itself) to the prediction. Metric names get `suffix` appended.
struct FusionReference {
  const TriangleMesh* surface = nullptr;
  const TriangleMesh* seen = nullptr;
  std::string suffix;
};
// Writes the frame list bench/peers/open3d_tsdf.py reads (a depth PNG and T_world_cam per line).
bool WriteFusionFrameList(const FusionFrames& frames, const std::filesystem::path& path);
// One case at one voxel size: telemesh's TsdfVolume and, with options.peers, Open3D's volumes
// (each with glibc's defaults and tuned malloc), timed and scored against every reference.
void RunFusionCase(const std::string& case_name, const FusionFrames& frames,
                   const std::filesystem::path& frame_list, float voxel_m,
                   std::span<const FusionReference> references, const BenchOptions& options,
                   const std::filesystem::path& scratch, const Parallel& pool, BenchReport& report);
// The simulated room with its exact surface, clean and with Kinect v1 noise
// (bench_fusion_room.cpp); part of the fusion suite.
int RunBenchFusionRoom(const BenchOptions& options, const Parallel& pool,
                       const std::filesystem::path& scratch, BenchReport& report);

}  // namespace telemesh::app
