// telemesh bench telepresence: the capture pipeline per frame on the simulated studio (Kinect v2
// front/back, noise on, wave) for every surface method at 5 mm and 1 cm, against the person's exact
// surface (whole, and the part the cameras see); and one ZED Mini upper body (seed 002's setting)
// with the occupancy method. Median over the frames; the published seed figures go beside ours.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <memory>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "bench.hpp"
#include "cli.hpp"
#include "progress.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/eval/triangle_bvh.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/eval/visibility.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::app {
namespace {

struct Capture {
  std::vector<FrameSet> sets;
  std::vector<TriangleMesh> truth;    // the person's exact surface, for evaluated frames
  std::vector<TriangleMesh> visible;  // its part some camera sees
  std::vector<std::size_t> evaluated; // indices into sets
  Rig rig;
};

// Renders `frames` frame sets (depth and masks, no colour: texture is not part of the pipeline
// yet) and the ground truth of every `eval_every`-th.
Expected<Capture> RenderStudio(const sim::StudioConfig& config, int frames, int eval_every,
                               const Parallel& pool) {
  TELEMESH_ASSIGN_OR_RETURN(auto studio, sim::Studio::Create(config, pool));
  Capture c;
  c.rig = studio->rig();
  sim::StudioTruth truth;
  for (int i = 0; i < frames; ++i) {
    FrameSet set;
    const bool eval = eval_every > 0 && i % eval_every == eval_every / 2;
    TELEMESH_RETURN_IF_ERROR(studio->Render(i, pool, set, eval ? &truth : nullptr));
    c.sets.push_back(std::move(set));
    if (!eval) continue;
    TriangleMesh person;
    for (const sim::Person& p : studio->scene().people) {
      const auto base = static_cast<std::uint32_t>(person.positions.size());
      person.positions.insert(person.positions.end(), p.posed.positions.begin(),
                              p.posed.positions.end());
      for (Triangle t : p.posed.triangles) {
        person.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
      }
    }
    std::vector<eval::ReferenceView> views;
    for (std::size_t k = 0; k < studio->true_rig().size(); ++k) {
      views.push_back({&studio->true_rig().sensors[k].depth_camera, truth.T_world_depth[k],
                       &truth.views[k].depth, nullptr, 0});
    }
    c.visible.push_back(eval::VisibleSubmesh(person, views));
    c.truth.push_back(std::move(person));
    c.evaluated.push_back(static_cast<std::size_t>(i));
  }
  return c;
}

struct MethodCase {
  pipeline::SurfaceMethod method;
  float voxel_m;
};

void RunCase(const std::string& case_name, const Capture& capture,
             const pipeline::CaptureConfig& config, const Parallel& pool, BenchReport& report,
             bool accuracy) {
  pipeline::CapturePipeline pipe(capture.rig, config);
  for (std::size_t i = 0; i < std::min<std::size_t>(3, capture.sets.size()); ++i) {
    (void)pipe.Process(capture.sets[i], pool);  // warm-up: buffers, pools, TBB's threads
  }
  std::vector<double> total, undistort, segment, fuse, mesh, cleanup, triangles, points;
  eval::SurfaceMetrics sum_all, sum_seen;
  double f5 = 0, f10 = 0, f5_seen = 0, f10_seen = 0;
  std::size_t evaluated = 0, next_eval = 0;
  const eval::SurfaceMetricsConfig mc{.samples = 100000, .seed = 1, .thresholds_m = {0.005, 0.01}};
  for (std::size_t i = 0; i < capture.sets.size(); ++i) {
    const pipeline::CaptureResult r = pipe.Process(capture.sets[i], pool);
    total.push_back(r.times.total_ms());
    undistort.push_back(r.times.undistort_ms);
    segment.push_back(r.times.segment_ms);
    fuse.push_back(r.times.fuse_ms);
    mesh.push_back(r.times.mesh_ms);
    cleanup.push_back(r.times.cleanup_ms);
    triangles.push_back(static_cast<double>(r.mesh.num_triangles()));
    points.push_back(static_cast<double>(r.points));
    if (!accuracy || next_eval >= capture.evaluated.size() || capture.evaluated[next_eval] != i) {
      continue;
    }
    if (!r.mesh.empty()) {
      const auto all = eval::CompareMeshes(r.mesh, capture.truth[next_eval], mc, pool);
      const auto seen = eval::CompareMeshes(r.mesh, capture.visible[next_eval], mc, pool);
      sum_all.accuracy_mean_m += all.accuracy_mean_m;
      sum_all.accuracy_median_m += all.accuracy_median_m;
      sum_all.completeness_mean_m += all.completeness_mean_m;
      sum_all.chamfer_m += all.chamfer_m;
      sum_seen.completeness_mean_m += seen.completeness_mean_m;
      sum_seen.chamfer_m += seen.chamfer_m;
      f5 += all.scores[0].fscore;
      f10 += all.scores[1].fscore;
      f5_seen += seen.scores[0].fscore;
      f10_seen += seen.scores[1].fscore;
    }
    ++evaluated;  // an empty mesh scores 0
    ++next_eval;
  }
  const std::string variant(pipeline::SurfaceMethodName(config.method));
  report.AddFrameTimes(case_name, "telemesh", total, variant);
  report.Add(case_name, "telemesh", "undistort_ms", Summarize(undistort).median, "ms", variant);
  report.Add(case_name, "telemesh", "segment_ms", Summarize(segment).median, "ms", variant);
  report.Add(case_name, "telemesh", "fuse_ms", Summarize(fuse).median, "ms", variant);
  report.Add(case_name, "telemesh", "mesh_ms", Summarize(mesh).median, "ms", variant);
  report.Add(case_name, "telemesh", "cleanup_ms", Summarize(cleanup).median, "ms", variant);
  report.Add(case_name, "telemesh", "triangles", Summarize(triangles).median, "", variant);
  if (Summarize(points).median > 0) {
    report.Add(case_name, "telemesh", "points", Summarize(points).median, "", variant);
  }
  if (evaluated == 0) return;
  const auto n = static_cast<double>(evaluated);
  report.Add(case_name, "telemesh", "fscore_5mm", f5 / n, "", variant);
  report.Add(case_name, "telemesh", "fscore_1cm", f10 / n, "", variant);
  report.Add(case_name, "telemesh", "chamfer_mm", 1000 * sum_all.chamfer_m / n, "mm", variant);
  report.Add(case_name, "telemesh", "accuracy_mm", 1000 * sum_all.accuracy_mean_m / n, "mm",
             variant);
  report.Add(case_name, "telemesh", "accuracy_median_mm", 1000 * sum_all.accuracy_median_m / n,
             "mm", variant);
  report.Add(case_name, "telemesh", "completeness_mm", 1000 * sum_all.completeness_mean_m / n,
             "mm", variant);
  report.Add(case_name, "telemesh", "fscore_5mm_visible", f5_seen / n, "", variant);
  report.Add(case_name, "telemesh", "fscore_1cm_visible", f10_seen / n, "", variant);
  report.Add(case_name, "telemesh", "chamfer_mm_visible", 1000 * sum_seen.chamfer_m / n, "mm",
             variant);
  report.Add(case_name, "telemesh", "completeness_mm_visible",
             1000 * sum_seen.completeness_mean_m / n, "mm", variant);
}

// The real person (uva_kinect_person_360, one Kinect, the subject turning): frames k and k + 50 as
// a front/back rig through their poses; the masked points of frame k + 25 (a side view neither
// camera saw) against each method's mesh.
int RunRealPerson(const BenchOptions& options, const Parallel& pool, BenchReport& report) {
  const std::filesystem::path dir =
      std::filesystem::path(options.data_dir) / "uva_kinect_person_360";
  auto source = io::OpenSource(dir);
  if (!source) {
    spdlog::warn("bench telepresence: real-person case skipped: {}", source.error().message);
    return kExitOk;
  }
  std::vector<FrameSet> all;
  FrameSet set;
  while (all.size() < 100) {
    auto more = (*source)->Next(set);
    if (!more) return Fail(more.error());
    if (!*more) break;
    if (!set.T_world_rig_gt || set.frames.empty()) continue;
    all.push_back(set);
  }
  const SensorCalibration& cam = (*source)->rig().sensors.at(0);
  const std::vector<std::size_t> starts = options.quick ? std::vector<std::size_t>{0}
                                                        : std::vector<std::size_t>{0, 10, 20};
  report.input()["real_person"] = {{"dataset", "uva_kinect_person_360"},
                                   {"rig_frames", "k, k+50"},
                                   {"held_out", "k+25"},
                                   {"k", starts}};
  const std::vector<MethodCase> cases = {
      {pipeline::SurfaceMethod::kTsdf, 0.01f},      {pipeline::SurfaceMethod::kTsdf, 0.005f},
      {pipeline::SurfaceMethod::kOccupancy, 0.01f}, {pipeline::SurfaceMethod::kHoppe, 0.01f},
      {pipeline::SurfaceMethod::kHoppe, 0.005f},    {pipeline::SurfaceMethod::kOrganized, 0.01f},
  };
  for (const MethodCase& c : cases) {
    double median_sum = 0, p90_sum = 0;
    std::size_t runs = 0;
    for (std::size_t k : starts) {
      if (k + 50 >= all.size()) continue;
      Rig rig;
      FrameSet pair;
      for (std::size_t j : {k, k + 50}) {
        SensorCalibration s = cam;
        s.name = fmt::format("frame{}", j);
        s.T_rig_depth = *all[j].T_world_rig_gt * cam.T_rig_depth;
        rig.sensors.push_back(s);
        RGBDFrame f = all[j].frames[0];
        f.sensor_id = static_cast<std::uint32_t>(rig.sensors.size() - 1);
        f.t_capture_ns = 0;
        pair.frames.push_back(std::move(f));
      }
      pipeline::CaptureConfig config;
      config.method = c.method;
      config.voxel_m = c.voxel_m;
      pipeline::CapturePipeline pipe(rig, config);
      const pipeline::CaptureResult r = pipe.Process(pair, pool);
      if (r.mesh.empty()) continue;
      // The held-out view's masked points in the world.
      const RGBDFrame& held = all[k + 25].frames[0];
      const Transform3f T = (*all[k + 25].T_world_rig_gt * cam.T_rig_depth).cast<float>();
      std::vector<Eigen::Vector3f> pts;
      for (int y = 0; y < held.depth.height(); ++y) {
        for (int x = 0; x < held.depth.width(); ++x) {
          if (held.depth.raw(x, y) == 0 || held.mask.empty() || held.mask(x, y) == 0) continue;
          const Eigen::Vector3d p = cam.depth_camera.Unproject({x, y}, held.depth.MetresAt(x, y));
          pts.push_back(T * p.cast<float>());
        }
      }
      const eval::TriangleBvh bvh(r.mesh);
      std::vector<float> d = eval::DistancesToSurface(pts, bvh, pool);
      if (d.empty()) continue;
      std::sort(d.begin(), d.end());
      median_sum += d[d.size() / 2];
      p90_sum += d[d.size() * 9 / 10];
      ++runs;
    }
    if (runs == 0) continue;
    const std::string name =
        c.method == pipeline::SurfaceMethod::kOrganized
            ? "uva-person/organized"
            : fmt::format("uva-person/{}mm", static_cast<int>(c.voxel_m * 1000 + 0.5f));
    const std::string variant(pipeline::SurfaceMethodName(c.method));
    report.Add(name, "telemesh", "heldout_median_mm", 1000 * median_sum / static_cast<double>(runs),
               "mm", variant);
    report.Add(name, "telemesh", "heldout_p90_mm", 1000 * p90_sum / static_cast<double>(runs), "mm",
               variant);
  }
  return kExitOk;
}

void AddPublished(BenchReport& report) {
  // Seed 000 Table 1: the whole pipeline on two Kinect v2 (its own hardware).
  report.Add({"seed-000-table-1", "seed-000", "ms_per_frame", 27, "ms", true, "hoppe"});
  report.Add({"seed-000-table-1", "seed-000", "fps", 78, "fps", true, "hoppe"});
  report.Add({"seed-000-table-1", "seed-000", "triangles", 12303, "", true, "hoppe"});
  // Seed 002 Table I, about 105K points of an upper body from one ZED Mini (C#, i5-9400F).
  report.Add({"desk-zed-mini/10mm", "seed-002", "ms_per_frame", 9, "ms", true, "occupancy"});
  report.Add({"desk-zed-mini/5mm", "seed-002", "ms_per_frame", 63, "ms", true, "occupancy"});
}

}  // namespace

int RunBenchTelepresence(const BenchOptions& options, BenchReport& report) {
  const Parallel& pool = Pool();
  const int frames = options.quick ? 12 : 100;
  const int eval_every = options.quick ? 6 : 10;

  sim::StudioConfig studio;
  studio.color = sim::ColorMode::kNone;
  spdlog::info("bench telepresence: rendering {} studio frame sets (kinect-v2, front-back, wave)",
               frames);
  auto capture = RenderStudio(studio, frames, eval_every, pool);
  if (!capture) return Fail(capture.error());
  report.input()["studio"] = {{"profile", studio.profile}, {"rig", studio.rig},
                              {"motion", "wave"},          {"noise", studio.noise},
                              {"frames", frames},          {"evaluated_frames", capture->evaluated.size()}};

  const std::vector<MethodCase> cases = {
      {pipeline::SurfaceMethod::kTsdf, 0.01f},      {pipeline::SurfaceMethod::kTsdf, 0.005f},
      {pipeline::SurfaceMethod::kOccupancy, 0.01f}, {pipeline::SurfaceMethod::kOccupancy, 0.005f},
      {pipeline::SurfaceMethod::kHoppe, 0.01f},     {pipeline::SurfaceMethod::kHoppe, 0.005f},
      {pipeline::SurfaceMethod::kOrganized, 0.01f},
  };
  Progress progress("bench telepresence", static_cast<std::int64_t>(cases.size()) + 2);
  std::int64_t done = 0;
  for (const MethodCase& c : cases) {
    pipeline::CaptureConfig config;
    config.method = c.method;
    config.voxel_m = c.voxel_m;
    if (c.method == pipeline::SurfaceMethod::kOccupancy) config.cleanup.taubin_iterations = 5;
    const std::string name =
        c.method == pipeline::SurfaceMethod::kOrganized
            ? "studio/organized"
            : fmt::format("studio/{}mm", static_cast<int>(c.voxel_m * 1000 + 0.5f));
    RunCase(name, *capture, config, pool, report, true);
    progress.Update(++done);
  }

  // Seed 002's setting: one ZED Mini 0.8 m in front of an upper body, occupancy, speed only.
  sim::StudioConfig desk;
  desk.rig = "desk";
  desk.profile = "zed-mini";
  desk.color = sim::ColorMode::kNone;
  auto upper = RenderStudio(desk, options.quick ? 12 : 100, 0, pool);
  if (!upper) return Fail(upper.error());
  report.input()["desk"] = {{"profile", desk.profile}, {"rig", desk.rig}, {"frames", upper->sets.size()}};
  for (float voxel : {0.01f, 0.005f}) {
    pipeline::CaptureConfig config;
    config.method = pipeline::SurfaceMethod::kOccupancy;
    config.voxel_m = voxel;
    RunCase(fmt::format("desk-zed-mini/{}mm", static_cast<int>(voxel * 1000 + 0.5f)), *upper,
            config, pool, report, false);
    progress.Update(++done);
  }
  progress.Finish();
  if (const int rc = RunRealPerson(options, pool, report); rc != kExitOk) return rc;
  if (const int rc = RunBenchTelepresenceTexture(options, pool, report); rc != kExitOk) return rc;
  AddPublished(report);
  report.Add("all", "telemesh", "peak_rss_mb", PeakRssMb(), "MiB");
  return kExitOk;
}

}  // namespace telemesh::app
