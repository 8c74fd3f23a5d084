#include <algorithm>
#include <vector>

#include <fmt/format.h>

#include "telemesh/harness/internal/telepresence.hpp"
#include "telemesh/harness/scoring.hpp"

namespace telemesh::harness {

std::string VariantName(const pipeline::CaptureConfig& config) {
  std::string name(pipeline::SurfaceMethodName(config.method));
  if (config.method == pipeline::SurfaceMethod::kHoppe &&
      config.hoppe_normals != pipeline::HoppeNormals::kGrid) {
    name.append("-").append(pipeline::HoppeNormalsName(config.hoppe_normals));
  }
  if (config.method == pipeline::SurfaceMethod::kOrganized && !config.stitch) {
    name.append("-no-stitch");
  }
  if (config.cleanup.min_component_triangles == 0) name.append("-all-components");
  return name;
}

std::string VoxelName(float voxel_m) {
  return fmt::format("{}mm", static_cast<int>(voxel_m * 1000 + 0.5f));
}

double RunCase(const std::string& case_name, const StudioCapture& capture,
               const pipeline::CaptureConfig& config, const Parallel& pool, BenchReport& report,
               const CaseOptions& options) {
  pipeline::CapturePipeline pipe(capture.rig, config);
  for (std::size_t i = 0; i < std::min<std::size_t>(3, capture.sets.size()); ++i) {
    (void)pipe.Process(capture.sets[i], pool);  // warm-up: buffers, pools, TBB's threads
  }
  std::vector<double> total, undistort, cleanup_depth, segment, fuse, mesh, fuse_mesh, cleanup,
      texture, triangulate, stitch, triangles, points;
  ScoreSum scores;
  std::size_t next_eval = 0;
  pipeline::CaptureResult r;  // reused, as a live loop does
  for (std::size_t i = 0; i < capture.sets.size(); ++i) {
    pipe.Process(capture.sets[i], pool, r);
    const pipeline::StageTimes& t = r.times;
    total.push_back(t.total_ms());
    undistort.push_back(t.undistort_ms);
    cleanup_depth.push_back(t.depth_cleanup_ms);
    segment.push_back(t.segment_ms);
    fuse.push_back(t.fuse_ms);
    mesh.push_back(t.mesh_ms);
    fuse_mesh.push_back(t.fuse_ms + t.mesh_ms);
    cleanup.push_back(t.cleanup_ms);
    texture.push_back(t.texture_ms);
    triangulate.push_back(t.triangulate_ms);
    stitch.push_back(t.stitch_ms);
    triangles.push_back(static_cast<double>(r.mesh.num_triangles()));
    points.push_back(static_cast<double>(r.points));
    if (!options.accuracy || next_eval >= capture.evaluated.size() ||
        capture.evaluated[next_eval] != i) {
      continue;
    }
    scores.Add(r.mesh, capture.truth[next_eval], capture.visible[next_eval], pool);
    ++next_eval;
  }
  const std::string variant = options.variant.empty() ? VariantName(config) : options.variant;
  const auto add = [&](const char* metric, const std::vector<double>& ms) {
    report.Add(case_name, "telemesh", metric, Summarize(ms).median, "ms", variant);
  };
  report.AddFrameTimes(case_name, "telemesh", total, variant);
  add("undistort_ms", undistort);
  add("depth_cleanup_ms", cleanup_depth);
  add("segment_ms", segment);
  add("fuse_ms", fuse);
  add("mesh_ms", mesh);
  if (config.method == pipeline::SurfaceMethod::kOrganized) {
    add("triangulate_ms", triangulate);
    add("stitch_ms", stitch);
  }
  const double fuse_mesh_ms = Summarize(fuse_mesh).median;
  add("fuse_mesh_ms", fuse_mesh);
  add("cleanup_ms", cleanup);
  if (options.texture) {
    add("texture_ms", texture);
    report.Add(case_name, "telemesh", "texture_ms_p90", Summarize(texture).p90, "ms", variant);
  }
  report.Add(case_name, "telemesh", "triangles", Summarize(triangles).median, "", variant);
  if (Summarize(points).median > 0) {
    report.Add(case_name, "telemesh", "points", Summarize(points).median, "", variant);
  }
  scores.Report(report, case_name, "telemesh", variant);
  return fuse_mesh_ms;
}

}  // namespace telemesh::harness
