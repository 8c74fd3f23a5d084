// The fusion suite's parts shared by its cases (fusion_suite.cpp, fusion_room.cpp; not the
// harness's API).
#pragma once

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/error.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/harness/suite.hpp"

namespace telemesh::harness {

// Depth frames with their poses, fused by every system of a case.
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

// Writes the frame list bench/peers/open3d_tsdf.py reads: per frame one line of its depth PNG's
// path and the 16 entries of T_world_cam, row-major, each with 17 significant digits (exact).
Status WriteFusionFrameList(const FusionFrames& frames, const std::filesystem::path& path);

// Scores `mesh` against every reference with `samples` samples per surface: fscore_5mm,
// fscore_1cm, chamfer_mm, accuracy_mm and completeness_mm (each with the reference's suffix) as
// records of (case_name, system, variant). An empty mesh adds nothing.
void AddFusionAccuracy(BenchReport& report, const std::string& case_name, const std::string& system,
                       const std::string& variant, const TriangleMesh& mesh,
                       std::span<const FusionReference> references, std::size_t samples,
                       const Parallel& pool);

// One case at one voxel size: telemesh's TsdfVolume and, with options.peers, Open3D's volumes
// (each with glibc's defaults and tuned malloc), timed and scored against every reference.
void RunFusionCase(const SuiteContext& ctx, const std::string& case_name,
                   const FusionFrames& frames, const std::filesystem::path& frame_list,
                   float voxel_m, std::span<const FusionReference> references,
                   const std::filesystem::path& scratch, BenchReport& report);

// The simulated room with its exact surface, clean and with Kinect v1 noise (fusion_room.cpp).
Status RunFusionRoom(const SuiteContext& ctx, const std::filesystem::path& scratch,
                     BenchReport& report);

}  // namespace telemesh::harness
