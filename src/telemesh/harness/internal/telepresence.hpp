// The telepresence suite's parts and the per-case runner they share (not the harness's API).
#pragma once

#include <string>

#include "telemesh/core/parallel.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/harness/studio_truth.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/pipeline/capture.hpp"

namespace telemesh::harness {

// "tsdf", and what differs from the method's defaults: "hoppe-knn-tree", "organized-no-stitch",
// "tsdf-all-components".
std::string VariantName(const pipeline::CaptureConfig& config);
// "10mm", "5mm".
std::string VoxelName(float voxel_m);

struct CaseOptions {
  bool accuracy = true;  // score the evaluated frames against the truth
  bool texture = false;  // also write texture_ms (the frames have colour)
  std::string variant;   // "" = VariantName(config)
};

// Runs the pipeline on every frame set of `capture` (the first three twice: warm-up) into one
// reused result, as a live loop does, and writes the per-frame medians as `case_name`'s telemesh
// rows: ms_per_frame (the whole frame), ms_per_frame_p90, fps, every stage time (the old and the
// accurately named ones), fuse_mesh_ms, triangles, points and, with accuracy, the scores. Returns
// the median of fusion plus mesh extraction (what the peers do) in ms.
double RunCase(const std::string& case_name, const StudioCapture& capture,
               const pipeline::CaptureConfig& config, const Parallel& pool, BenchReport& report,
               const CaseOptions& options);

// The real person (uva_kinect_person_360, one Kinect, the subject turning): for each k of `starts`,
// frames k and k + 50 as a front/back rig through their poses, and the masked points of frame
// k + 25 (a side view neither camera saw) in the world. The dataset's error when it is missing.
struct RealPersonPair {
  std::size_t k = 0;
  Rig rig;
  FrameSet set;
  std::vector<Eigen::Vector3f> held_out;
};
Expected<std::vector<RealPersonPair>> LoadRealPersonPairs(const SuiteOptions& options,
                                                          const std::vector<std::size_t>& starts);

// The texture modes from held-out views (telepresence_texture.cpp).
Status RunTelepresenceTexture(const SuiteContext& ctx, BenchReport& report);
// `telemesh calibrate`'s acceptance: the ball against scene ICP (telepresence_calibration.cpp).
Status RunTelepresenceCalibration(const SuiteContext& ctx, BenchReport& report);
// The whole frame from raw depth and colour to the textured mesh, per texture mode
// (telepresence_textured.cpp).
Status RunTelepresenceTextured(const SuiteContext& ctx, BenchReport& report);

}  // namespace telemesh::harness
