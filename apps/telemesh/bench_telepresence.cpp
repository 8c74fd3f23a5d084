// telemesh bench telepresence: the capture pipeline per frame on the simulated studio (Kinect v2
// front/back, noise on, wave) for every surface method at 5 mm and 1 cm, against the person's exact
// surface (whole, and the part the cameras see); and one ZED Mini upper body (seed 002's setting)
// with the occupancy method. Median over the frames; the published seed figures go beside ours.
// With --peers, Open3D's ScalableTSDFVolume and VoxelBlockGrid and PCL's OrganizedFastMesh /
// MarchingCubesHoppe mesh exactly the depth our pipeline fused (bench/peers/), scored with the same
// metrics (docs/telepresence.md, "Peers").
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <unordered_map>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "bench.hpp"
#include "cli.hpp"
#include "progress.hpp"
#include "telemesh/core/bvh.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/eval/visibility.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/meshing/cleanup.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::app {
namespace {

namespace fs = std::filesystem;

// glibc settings under which the peers allocate fastest here (PITFALLS.md); peers run both ways.
constexpr const char* kMallocTuned =
    "MALLOC_TRIM_THRESHOLD_=68719476736 MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TOP_PAD_=268435456";

struct Capture {
  std::vector<FrameSet> sets;
  std::vector<TriangleMesh> truth;     // the person's exact surface, for evaluated frames
  std::vector<TriangleMesh> visible;   // its part some camera sees
  std::vector<std::size_t> evaluated;  // indices into sets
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
  pipeline::HoppeNormals normals = pipeline::HoppeNormals::kGrid;
  bool stitch = true;
  bool remove_components = true;  // false: every component kept, as the peers' raw meshes
  void Apply(pipeline::CaptureConfig& config) const {
    config.method = method;
    config.voxel_m = voxel_m;
    config.hoppe_normals = normals;
    config.stitch = stitch;
    if (!remove_components) config.cleanup.min_component_triangles = 0;
  }
};

// The method, and what differs from its defaults: "hoppe-knn-tree", "organized-no-stitch",
// "tsdf-all-components".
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

// Scores against the ground truth, summed over the evaluated frames (an empty mesh scores 0).
struct ScoreSum {
  eval::SurfaceMetrics all, seen;
  double f5 = 0, f10 = 0, f5_seen = 0, f10_seen = 0;
  std::size_t n = 0;

  void Add(const TriangleMesh& mesh, const TriangleMesh& truth, const TriangleMesh& visible,
           const Parallel& pool) {
    ++n;
    if (mesh.empty() || mesh.triangles.empty()) return;
    const eval::SurfaceMetricsConfig mc{
        .samples = 100000, .seed = 1, .thresholds_m = {0.005, 0.01}};
    const auto a = eval::CompareMeshes(mesh, truth, mc, pool);
    const auto v = eval::CompareMeshes(mesh, visible, mc, pool);
    all.accuracy_mean_m += a.accuracy_mean_m;
    all.accuracy_median_m += a.accuracy_median_m;
    all.completeness_mean_m += a.completeness_mean_m;
    all.chamfer_m += a.chamfer_m;
    seen.completeness_mean_m += v.completeness_mean_m;
    seen.chamfer_m += v.chamfer_m;
    f5 += a.scores[0].fscore;
    f10 += a.scores[1].fscore;
    f5_seen += v.scores[0].fscore;
    f10_seen += v.scores[1].fscore;
  }

  void Report(BenchReport& report, const std::string& case_name, const std::string& system,
              const std::string& variant) const {
    if (n == 0) return;
    const auto k = static_cast<double>(n);
    report.Add(case_name, system, "fscore_5mm", f5 / k, "", variant);
    report.Add(case_name, system, "fscore_1cm", f10 / k, "", variant);
    report.Add(case_name, system, "chamfer_mm", 1000 * all.chamfer_m / k, "mm", variant);
    report.Add(case_name, system, "accuracy_mm", 1000 * all.accuracy_mean_m / k, "mm", variant);
    report.Add(case_name, system, "accuracy_median_mm", 1000 * all.accuracy_median_m / k, "mm",
               variant);
    report.Add(case_name, system, "completeness_mm", 1000 * all.completeness_mean_m / k, "mm",
               variant);
    report.Add(case_name, system, "fscore_5mm_visible", f5_seen / k, "", variant);
    report.Add(case_name, system, "fscore_1cm_visible", f10_seen / k, "", variant);
    report.Add(case_name, system, "chamfer_mm_visible", 1000 * seen.chamfer_m / k, "mm", variant);
    report.Add(case_name, system, "completeness_mm_visible", 1000 * seen.completeness_mean_m / k,
               "mm", variant);
  }
};

// Runs the pipeline on every frame set; returns the median of fusion plus mesh extraction (the
// part the peers do) in ms.
double RunCase(const std::string& case_name, const Capture& capture,
               const pipeline::CaptureConfig& config, const Parallel& pool, BenchReport& report,
               bool accuracy) {
  pipeline::CapturePipeline pipe(capture.rig, config);
  for (std::size_t i = 0; i < std::min<std::size_t>(3, capture.sets.size()); ++i) {
    (void)pipe.Process(capture.sets[i], pool);  // warm-up: buffers, pools, TBB's threads
  }
  std::vector<double> total, undistort, segment, fuse, mesh, fuse_mesh, cleanup, triangles, points;
  ScoreSum scores;
  std::size_t next_eval = 0;
  pipeline::CaptureResult r;  // reused, as a live loop does
  for (std::size_t i = 0; i < capture.sets.size(); ++i) {
    pipe.Process(capture.sets[i], pool, r);
    total.push_back(r.times.total_ms());
    undistort.push_back(r.times.undistort_ms);
    segment.push_back(r.times.segment_ms);
    fuse.push_back(r.times.fuse_ms);
    mesh.push_back(r.times.mesh_ms);
    fuse_mesh.push_back(r.times.fuse_ms + r.times.mesh_ms);
    cleanup.push_back(r.times.cleanup_ms);
    triangles.push_back(static_cast<double>(r.mesh.num_triangles()));
    points.push_back(static_cast<double>(r.points));
    if (!accuracy || next_eval >= capture.evaluated.size() || capture.evaluated[next_eval] != i) {
      continue;
    }
    scores.Add(r.mesh, capture.truth[next_eval], capture.visible[next_eval], pool);
    ++next_eval;
  }
  const std::string variant = VariantName(config);
  report.AddFrameTimes(case_name, "telemesh", total, variant);
  report.Add(case_name, "telemesh", "undistort_ms", Summarize(undistort).median, "ms", variant);
  report.Add(case_name, "telemesh", "segment_ms", Summarize(segment).median, "ms", variant);
  report.Add(case_name, "telemesh", "fuse_ms", Summarize(fuse).median, "ms", variant);
  report.Add(case_name, "telemesh", "mesh_ms", Summarize(mesh).median, "ms", variant);
  const double fuse_mesh_ms = Summarize(fuse_mesh).median;
  report.Add(case_name, "telemesh", "fuse_mesh_ms", fuse_mesh_ms, "ms", variant);
  report.Add(case_name, "telemesh", "cleanup_ms", Summarize(cleanup).median, "ms", variant);
  report.Add(case_name, "telemesh", "triangles", Summarize(triangles).median, "", variant);
  if (Summarize(points).median > 0) {
    report.Add(case_name, "telemesh", "points", Summarize(points).median, "", variant);
  }
  scores.Report(report, case_name, "telemesh", variant);
  return fuse_mesh_ms;
}

// --- Peers (bench/peers/): they get exactly the depth our pipeline fused. ---

// Writes each camera's input as CapturePipeline::LastInput leaves it after processing `set` (the
// undistorted, cleaned depth with the pixels outside the mask zeroed, the ideal intrinsics, the
// camera-to-world pose) as DIR/set<index>_cam<k>.png and one line of `list` (the format
// bench/peers/open3d_capture.py documents). T_world_rig is the identity (a fixed rig).
Status ExportSet(pipeline::CapturePipeline& pipe, const Rig& rig, const FrameSet& set,
                 std::size_t index, const Parallel& pool, const fs::path& dir, std::ostream& list) {
  (void)pipe.Process(set, pool);
  Image<std::uint16_t> masked;
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= rig.size()) continue;
    const auto in = pipe.LastInput(f.sensor_id);
    masked = in.depth.raw;
    if (in.mask.size() == masked.size()) {
      for (std::size_t i = 0; i < masked.size(); ++i) {
        if (in.mask.data()[i] == 0) masked.data()[i] = 0;
      }
    }
    const fs::path png = dir / fmt::format("set{:04d}_cam{}.png", index, f.sensor_id);
    TELEMESH_RETURN_IF_ERROR(io::WriteDepthPng(png, masked.view(), 1));
    const PinholeIntrinsics& k = in.intrinsics;
    std::string line =
        fmt::format("{} {} {} {:.9g} {:.9g} {:.9g} {:.9g} {} {} {:.9g}", index, f.sensor_id,
                    png.string(), k.fx, k.fy, k.cx, k.cy, k.width, k.height, in.depth.units_per_m);
    const Eigen::Matrix4d T = rig.sensors[f.sensor_id].T_rig_depth.ToMatrix();
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) line.append(fmt::format(" {:.17g}", T(r, c)));
    }
    list << line << '\n';
  }
  if (!list) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot write", dir.string()));
  return {};
}

struct PeerRun {
  std::vector<std::size_t> sets;
  std::vector<double> fuse_ms, mesh_ms, triangles;
  std::map<std::size_t, fs::path> meshes;
  nlohmann::json json;
  bool ok = false;
};

// Runs a peer's command line (stderr into `log`) and reads the JSON object it prints.
PeerRun RunPeer(const std::string& command, bool tuned_malloc, const fs::path& log) {
  const std::string cmd = fmt::format("{}{} 2>{}", tuned_malloc ? kMallocTuned : "",
                                      tuned_malloc ? " " + command : command, log.string());
  PeerRun run;
  const std::optional<std::string> out = RunCapture(cmd);
  if (!out) return run;
  run.json = nlohmann::json::parse(*out, nullptr, false);
  const nlohmann::json& j = run.json;
  if (j.is_discarded() || !j.contains("sets") || !j.contains("fuse_ms") || !j.contains("mesh_ms"))
    return run;
  run.sets = j["sets"].get<std::vector<std::size_t>>();
  run.fuse_ms = j["fuse_ms"].get<std::vector<double>>();
  run.mesh_ms = j["mesh_ms"].get<std::vector<double>>();
  run.triangles = j["triangles"].get<std::vector<double>>();
  for (const auto& [k, v] : j["meshes"].items()) {
    run.meshes[static_cast<std::size_t>(std::stoul(k))] = v.get<std::string>();
  }
  run.ok = !run.sets.empty() && run.fuse_ms.size() == run.sets.size() &&
           run.mesh_ms.size() == run.sets.size();
  return run;
}

void WarnPeerFailed(const std::string& what, const fs::path& log) {
  std::string last;  // the last line of its stderr that says something (not just "Aborted")
  if (std::ifstream in(log); in) {
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty() && line != "Aborted" && line.find("core dumped") == std::string::npos) {
        last = line.substr(0, 300);
      }
    }
  }
  spdlog::warn(
      "bench telepresence: {} did not run or failed: {} (scripts/setup --peers installs it)", what,
      last.empty() ? "no message" : last);
}

// Records a peer's times like ours; returns its median fusion plus mesh extraction in ms.
double ReportPeerTimes(BenchReport& report, const std::string& case_name, const std::string& system,
                       const std::string& variant, const PeerRun& run) {
  std::vector<double> total;
  for (std::size_t i = 0; i < run.sets.size(); ++i)
    total.push_back(run.fuse_ms[i] + run.mesh_ms[i]);
  report.AddFrameTimes(case_name, system, total, variant);
  report.Add(case_name, system, "fuse_ms", Summarize(run.fuse_ms).median, "ms", variant);
  report.Add(case_name, system, "mesh_ms", Summarize(run.mesh_ms).median, "ms", variant);
  const double fuse_mesh_ms = Summarize(total).median;
  report.Add(case_name, system, "fuse_mesh_ms", fuse_mesh_ms, "ms", variant);
  report.Add(case_name, system, "triangles", Summarize(run.triangles).median, "", variant);
  return fuse_mesh_ms;
}

// Our mesh clean-up's first step (components under CleanupConfig::min_component_triangles go),
// applied to a peer's mesh so that both are scored after the same post-processing: stray pixels at
// a silhouette otherwise leave fragments metres away that our pipeline drops.
constexpr const char* kPeerCleaned = ", small components removed";
// PCL's marching cubes gives every triangle its own three vertices, so equal positions (to a
// micrometre) are welded first, or every triangle would be a component of its own.
TriangleMesh CleanedCopy(TriangleMesh mesh) {
  struct KeyHash {
    std::size_t operator()(const std::array<std::int64_t, 3>& k) const {
      return std::hash<std::int64_t>()(k[0] * 73856093 ^ k[1] * 19349663 ^ k[2] * 83492791);
    }
  };
  std::unordered_map<std::array<std::int64_t, 3>, std::uint32_t, KeyHash> index;
  std::vector<std::uint32_t> remap(mesh.positions.size());
  std::vector<Eigen::Vector3f> welded;
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    const Eigen::Vector3f& p = mesh.positions[i];
    const std::array<std::int64_t, 3> key = {std::llround(1e6 * static_cast<double>(p.x())),
                                             std::llround(1e6 * static_cast<double>(p.y())),
                                             std::llround(1e6 * static_cast<double>(p.z()))};
    auto [it, added] = index.emplace(key, static_cast<std::uint32_t>(welded.size()));
    if (added) welded.push_back(p);
    remap[i] = it->second;
  }
  TriangleMesh out;
  out.positions = std::move(welded);
  for (Triangle t : mesh.triangles) {
    out.triangles.push_back({remap[t[0]], remap[t[1]], remap[t[2]]});
  }
  mesh = std::move(out);
  meshing::MeshScratch scratch;
  (void)meshing::RemoveSmallComponents(mesh, pipeline::CleanupConfig{}.min_component_triangles,
                                       scratch);
  return mesh;
}

// Scores the meshes a peer wrote for the evaluated frame sets, as extracted and cleaned.
void ScorePeer(BenchReport& report, const std::string& case_name, const std::string& system,
               const std::string& variant, const PeerRun& run, const Capture& capture,
               const Parallel& pool) {
  ScoreSum raw, cleaned;
  for (std::size_t e = 0; e < capture.evaluated.size(); ++e) {
    auto it = run.meshes.find(capture.evaluated[e]);
    if (it == run.meshes.end()) continue;  // not run (a time limit)
    auto ply = io::ReadPly(it->second);
    if (!ply) {
      spdlog::warn("bench telepresence: {}: {}", system, ply.error().message);
      continue;
    }
    raw.Add(ply->mesh, capture.truth[e], capture.visible[e], pool);
    cleaned.Add(CleanedCopy(std::move(ply->mesh)), capture.truth[e], capture.visible[e], pool);
  }
  raw.Report(report, case_name, system, variant);
  cleaned.Report(report, case_name, system, variant + kPeerCleaned);
}

std::string JoinSets(const std::vector<std::size_t>& sets) {
  std::string s;
  for (std::size_t i : sets) s.append(s.empty() ? "" : ",").append(std::to_string(i));
  return s;
}

// The PCL peer lands beside this binary (bench/CMakeLists.txt) where PCL was found at build time.
fs::path PclPeerPath() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : self.parent_path() / "telemesh_pcl_mesh";
}

std::string Open3dCommand(const fs::path& list, float voxel_m, const pipeline::CaptureConfig& c,
                          int threads, const std::string& save, const fs::path& mesh_dir,
                          const char* volume = "legacy") {
  return fmt::format(
      "OMP_NUM_THREADS={} /usr/bin/python3 {}/bench/peers/open3d_capture.py --list {} --voxel {} "
      "--trunc {} --depth-max {} --volume {} --warmup 3{}",
      threads, SourceDir(), list.string(), voxel_m, c.truncation_voxels * voxel_m,
      c.depth.max_depth_m, volume,
      save.empty() ? std::string()
                   : fmt::format(" --save-sets {} --mesh-dir {}", save, mesh_dir.string()));
}

// Open3D ScalableTSDFVolume (fresh per frame set) at both voxels, both malloc settings, and the
// PCL peer's OrganizedFastMesh and MarchingCubesHoppe, on the studio frames. `ours` holds our
// fusion-plus-extraction medians by "method/voxel" for the speed ratios.
void RunStudioPeers(const Capture& capture, const std::map<std::string, double>& ours, bool quick,
                    const Parallel& pool, BenchReport& report) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("telemesh-bench-peers-{}", getpid());
  std::error_code ec;
  fs::create_directories(dir / "meshes", ec);
  const fs::path list_path = dir / "cameras.txt";
  spdlog::info("bench telepresence: exporting the fused depth of {} frame sets for the peers",
               capture.sets.size());
  {
    pipeline::CaptureConfig config;  // depth clean-up and masks are the same for every method
    pipeline::CapturePipeline pipe(capture.rig, config);
    std::ofstream list(list_path);
    list << "# set camera depth_png fx fy cx cy width height units_per_m T_world_cam(4x4)\n";
    for (std::size_t i = 0; i < capture.sets.size(); ++i) {
      if (auto st = ExportSet(pipe, capture.rig, capture.sets[i], i, pool, dir, list); !st) {
        spdlog::warn("bench telepresence: peers skipped: {}", st.error().message);
        fs::remove_all(dir, ec);
        return;
      }
    }
  }
  const std::string evaluated = JoinSets(capture.evaluated);
  const pipeline::CaptureConfig defaults;
  report.config()["peer_setup"] = {
      {"input", "the depth telemesh fused: undistorted, cleaned, pixels outside the mask zeroed"},
      {"truncation_voxels", defaults.truncation_voxels},
      {"max_depth_m", defaults.depth.max_depth_m},
      {"malloc_tuned", kMallocTuned},
      {"omp_threads", pool.threads()}};

  // Open3D: a fresh volume per frame set, each volume in its own process (PITFALLS.md): the legacy
  // ScalableTSDFVolume, and VoxelBlockGrid as shipped and with the half-pixel shift corrected.
  struct Volume {
    const char* arg;
    const char* name;
    const char* ratio;  // speed-up metric on our tsdf row
  };
  for (float voxel : {0.01f, 0.005f}) {
    const std::string case_name = "studio/" + VoxelName(voxel);
    std::map<std::string, double> best;  // by ratio metric
    for (const Volume v :
         {Volume{"legacy", "ScalableTSDFVolume", "speedup_vs_open3d"},
          Volume{"vbg", "VoxelBlockGrid", "speedup_vs_open3d_vbg"},
          Volume{"vbg-centred", "VoxelBlockGrid (cx, cy + 0.5)", "speedup_vs_open3d_vbg"}}) {
      for (bool tuned : {false, true}) {
        const std::string variant = fmt::format("{}{}", v.name, tuned ? ", tuned malloc" : "");
        spdlog::info("bench telepresence: {} open3d {}", case_name, variant);
        const fs::path meshes =
            dir / "meshes" / fmt::format("open3d-{}-{}", v.arg, VoxelName(voxel));
        fs::create_directories(meshes, ec);
        const PeerRun run = RunPeer(Open3dCommand(list_path, voxel, defaults, pool.threads(),
                                                  tuned ? "" : evaluated, meshes, v.arg),
                                    tuned, dir / "open3d.log");
        if (!run.ok) {
          WarnPeerFailed(fmt::format("Open3D {}", v.name), dir / "open3d.log");
          break;
        }
        const double t = ReportPeerTimes(report, case_name, "open3d", variant, run);
        auto [it, added] = best.emplace(v.ratio, t);
        if (!added) it->second = std::min(it->second, t);
        if (!tuned) ScorePeer(report, case_name, "open3d", variant, run, capture, pool);
      }
    }
    auto it = ours.find("tsdf/" + VoxelName(voxel));
    if (it == ours.end() || !(it->second > 0)) continue;
    for (const auto& [metric, theirs] : best) {
      report.Add(case_name, "telemesh", metric, theirs / it->second, "x", "tsdf");
    }
  }

  // PCL: OrganizedFastMesh on every frame set, MarchingCubesHoppe on the evaluated ones.
  const fs::path pcl = PclPeerPath();
  if (pcl.empty() || !fs::exists(pcl)) {
    spdlog::warn(
        "bench telepresence: PCL peer skipped: {} not built (libpcl-dev was not found at build "
        "time; scripts/setup --peers installs it)",
        pcl.empty() ? std::string("telemesh_pcl_mesh") : pcl.string());
    fs::remove_all(dir, ec);
    return;
  }
  const auto speedup = [&](const std::string& case_name, const std::string& key, double theirs) {
    auto it = ours.find(key);
    if (std::isfinite(theirs) && it != ours.end() && it->second > 0) {
      report.Add(case_name, "telemesh", "speedup_vs_pcl", theirs / it->second, "x",
                 key.substr(0, key.find('/')));
    }
  };
  {
    double best = std::numeric_limits<double>::infinity();
    for (bool tuned : {false, true}) {
      const std::string variant = tuned ? "OrganizedFastMesh, tuned malloc" : "OrganizedFastMesh";
      spdlog::info("bench telepresence: studio/organized pcl {}", variant);
      const fs::path meshes = dir / "meshes" / "pcl-ofm";
      fs::create_directories(meshes, ec);
      const std::string cmd = fmt::format(
          "{} --list {} --method ofm --angle-deg {} --warmup 3{}", pcl.string(), list_path.string(),
          pipeline::CaptureConfig{}.organized.min_edge_angle_deg,
          tuned ? std::string()
                : fmt::format(" --save-sets {} --mesh-dir {}", evaluated, meshes.string()));
      const PeerRun run = RunPeer(cmd, tuned, dir / "pcl.log");
      if (!run.ok) {
        WarnPeerFailed("PCL OrganizedFastMesh", dir / "pcl.log");
        break;
      }
      best = std::min(best, ReportPeerTimes(report, "studio/organized", "pcl", variant, run));
      if (!tuned) ScorePeer(report, "studio/organized", "pcl", variant, run, capture, pool);
    }
    speedup("studio/organized", "organized/10mm", best);
  }
  const std::size_t hoppe_points = 20000;
  const double hoppe_limit_s = quick ? 0 : 60;  // at least one frame set runs
  report.config()["peer_setup"]["pcl_hoppe"] = {
      {"points", hoppe_points},
      {"time_limit_s", hoppe_limit_s},
      {"normals", "NormalEstimation, 12 nearest neighbours, oriented to the camera"},
      {"distance_ignore_voxels", 3}};
  for (float voxel : {0.01f, 0.005f}) {
    const std::string case_name = "studio/" + VoxelName(voxel);
    double best = std::numeric_limits<double>::infinity();
    for (bool tuned : {false, true}) {
      const std::string variant = tuned ? "MarchingCubesHoppe, tuned malloc" : "MarchingCubesHoppe";
      spdlog::info("bench telepresence: {} pcl {} ({} points, {} s limit)", case_name, variant,
                   hoppe_points, hoppe_limit_s);
      const fs::path meshes = dir / "meshes" / fmt::format("pcl-hoppe-{}", VoxelName(voxel));
      fs::create_directories(meshes, ec);
      const std::string cmd = fmt::format(
          "{} --list {} --method hoppe --voxel {} --points {} --time-limit {} --warmup 0 --sets "
          "{}{}",
          pcl.string(), list_path.string(), voxel, hoppe_points, hoppe_limit_s, evaluated,
          tuned ? std::string()
                : fmt::format(" --save-sets {} --mesh-dir {}", evaluated, meshes.string()));
      const PeerRun run = RunPeer(cmd, tuned, dir / "pcl.log");
      if (!run.ok) {
        WarnPeerFailed("PCL MarchingCubesHoppe", dir / "pcl.log");
        break;
      }
      best = std::min(best, ReportPeerTimes(report, case_name, "pcl", variant, run));
      if (run.json.contains("points")) {
        report.Add(case_name, "pcl", "points",
                   Summarize(run.json["points"].get<std::vector<double>>()).median, "", variant);
        report.Add(case_name, "pcl", "full_points",
                   Summarize(run.json["full_points"].get<std::vector<double>>()).median, "",
                   variant);
      }
      report.Add(case_name, "pcl", "frames_run", static_cast<double>(run.sets.size()), "", variant);
      if (!tuned) ScorePeer(report, case_name, "pcl", variant, run, capture, pool);
    }
    speedup(case_name, "hoppe/" + VoxelName(voxel), best);
  }
  fs::remove_all(dir, ec);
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
  const std::vector<std::size_t> starts =
      options.quick ? std::vector<std::size_t>{0} : std::vector<std::size_t>{0, 10, 20};
  report.input()["real_person"] = {{"dataset", "uva_kinect_person_360"},
                                   {"rig_frames", "k, k+50"},
                                   {"held_out", "k+25"},
                                   {"k", starts}};
  // Per k: the front/back rig of frames k and k + 50, and the held-out view's masked points in the
  // world.
  struct Pair {
    std::size_t k = 0;
    Rig rig;
    FrameSet set;
    std::vector<Eigen::Vector3f> held_out;
  };
  std::vector<Pair> pairs;
  for (std::size_t k : starts) {
    if (k + 50 >= all.size()) continue;
    Pair& p = pairs.emplace_back();
    p.k = k;
    for (std::size_t j : {k, k + 50}) {
      SensorCalibration s = cam;
      s.name = fmt::format("frame{}", j);
      s.T_rig_depth = *all[j].T_world_rig_gt * cam.T_rig_depth;
      p.rig.sensors.push_back(s);
      RGBDFrame f = all[j].frames[0];
      f.sensor_id = static_cast<std::uint32_t>(p.rig.sensors.size() - 1);
      f.t_capture_ns = 0;
      p.set.frames.push_back(std::move(f));
    }
    const RGBDFrame& held = all[k + 25].frames[0];
    const Transform3f T = (*all[k + 25].T_world_rig_gt * cam.T_rig_depth).cast<float>();
    for (int y = 0; y < held.depth.height(); ++y) {
      for (int x = 0; x < held.depth.width(); ++x) {
        if (held.depth.raw(x, y) == 0 || held.mask.empty() || held.mask(x, y) == 0) continue;
        const Eigen::Vector3d q = cam.depth_camera.Unproject({x, y}, held.depth.MetresAt(x, y));
        p.held_out.push_back(T * q.cast<float>());
      }
    }
  }
  // Median and p90 of the held-out points' distances to a mesh, summed over the pairs.
  struct HeldOut {
    double median_sum = 0, p90_sum = 0;
    std::size_t runs = 0;
    void Add(const TriangleMesh& mesh, const std::vector<Eigen::Vector3f>& pts,
             const Parallel& pool) {
      if (mesh.empty() || mesh.triangles.empty()) return;
      const TriangleBvh bvh(mesh);
      std::vector<float> d = eval::DistancesToSurface(pts, bvh, pool);
      if (d.empty()) return;
      std::sort(d.begin(), d.end());
      median_sum += d[d.size() / 2];
      p90_sum += d[d.size() * 9 / 10];
      ++runs;
    }
    void Report(BenchReport& report, const std::string& name, const std::string& system,
                const std::string& variant) const {
      if (runs == 0) return;
      const auto n = static_cast<double>(runs);
      report.Add(name, system, "heldout_median_mm", 1000 * median_sum / n, "mm", variant);
      report.Add(name, system, "heldout_p90_mm", 1000 * p90_sum / n, "mm", variant);
    }
  };

  const std::vector<MethodCase> cases = {
      {pipeline::SurfaceMethod::kTsdf, 0.01f},
      {pipeline::SurfaceMethod::kTsdf, 0.005f},
      {pipeline::SurfaceMethod::kOccupancy, 0.01f},
      {pipeline::SurfaceMethod::kHoppe, 0.01f},
      {pipeline::SurfaceMethod::kHoppe, 0.005f},
      {pipeline::SurfaceMethod::kOrganized, 0.01f},
      {pipeline::SurfaceMethod::kHoppe, 0.01f, pipeline::HoppeNormals::kKnnTree},
      {pipeline::SurfaceMethod::kOrganized, 0.01f, pipeline::HoppeNormals::kGrid, false},
      // Like for like with the peers' raw meshes (their "small components removed" rows are
      // the other pair).
      {pipeline::SurfaceMethod::kTsdf, 0.01f, pipeline::HoppeNormals::kGrid, true, false},
      {pipeline::SurfaceMethod::kTsdf, 0.005f, pipeline::HoppeNormals::kGrid, true, false},
  };
  std::map<std::string, double> ours;  // fusion + extraction, median over the pairs, by case
  for (const MethodCase& c : cases) {
    HeldOut held;
    std::vector<double> fuse_mesh;
    for (const Pair& p : pairs) {
      pipeline::CaptureConfig config;
      c.Apply(config);
      pipeline::CapturePipeline pipe(p.rig, config);
      (void)pipe.Process(p.set, pool);  // warm-up, so that the time is not the first touch
      const pipeline::CaptureResult r = pipe.Process(p.set, pool);
      fuse_mesh.push_back(r.times.fuse_ms + r.times.mesh_ms);
      held.Add(r.mesh, p.held_out, pool);
    }
    if (held.runs == 0) continue;
    const std::string name = c.method == pipeline::SurfaceMethod::kOrganized
                                 ? "uva-person/organized"
                                 : "uva-person/" + VoxelName(c.voxel_m);
    pipeline::CaptureConfig applied;
    c.Apply(applied);
    const std::string variant = VariantName(applied);
    held.Report(report, name, "telemesh", variant);
    ours[name + "/" + variant] = Summarize(fuse_mesh).median;
    report.Add(name, "telemesh", "fuse_mesh_ms", Summarize(fuse_mesh).median, "ms", variant);
  }
  if (!options.peers || pairs.empty()) return kExitOk;

  // Peers on the same pairs: each gets the depth our pipeline fused for the pair.
  const fs::path tmp =
      fs::temp_directory_path() / fmt::format("telemesh-bench-peers-uva-{}", getpid());
  std::error_code ec;
  fs::create_directories(tmp, ec);
  const fs::path list_path = tmp / "cameras.txt";
  std::vector<std::size_t> ks;
  {
    std::ofstream list(list_path);
    list << "# set camera depth_png fx fy cx cy width height units_per_m T_world_cam(4x4)\n";
    for (const Pair& p : pairs) {
      pipeline::CapturePipeline pipe(p.rig, pipeline::CaptureConfig{});
      if (auto st = ExportSet(pipe, p.rig, p.set, p.k, pool, tmp, list); !st) {
        spdlog::warn("bench telepresence: real-person peers skipped: {}", st.error().message);
        fs::remove_all(tmp, ec);
        return kExitOk;
      }
      ks.push_back(p.k);
    }
  }
  // A peer's held-out distances, as extracted and cleaned like ours (kPeerCleaned).
  const auto held_out_of = [&](const PeerRun& run, const std::string& name,
                               const std::string& system, const std::string& variant) {
    HeldOut raw, cleaned;
    for (const Pair& p : pairs) {
      auto it = run.meshes.find(p.k);
      if (it == run.meshes.end()) continue;
      auto ply = io::ReadPly(it->second);
      if (!ply) continue;
      raw.Add(ply->mesh, p.held_out, pool);
      cleaned.Add(CleanedCopy(std::move(ply->mesh)), p.held_out, pool);
    }
    raw.Report(report, name, system, variant);
    cleaned.Report(report, name, system, variant + kPeerCleaned);
  };
  const pipeline::CaptureConfig defaults;
  for (float voxel : {0.01f, 0.005f}) {
    const std::string name = "uva-person/" + VoxelName(voxel);
    double best = std::numeric_limits<double>::infinity();
    for (bool tuned : {false, true}) {
      const std::string variant = tuned ? "ScalableTSDFVolume, tuned malloc" : "ScalableTSDFVolume";
      const fs::path meshes = tmp / fmt::format("open3d-{}", VoxelName(voxel));
      fs::create_directories(meshes, ec);
      // No warm-up set to spare: each pair is its own frame set; the first runs twice.
      std::string cmd = Open3dCommand(list_path, voxel, defaults, pool.threads(),
                                      tuned ? "" : JoinSets(ks), meshes);
      cmd.replace(cmd.find("--warmup 3"), 10, "--warmup 1");
      const PeerRun run = RunPeer(cmd, tuned, tmp / "open3d.log");
      if (!run.ok) {
        WarnPeerFailed("Open3D", tmp / "open3d.log");
        break;
      }
      best = std::min(best, ReportPeerTimes(report, name, "open3d", variant, run));
      if (tuned) continue;
      held_out_of(run, name, "open3d", variant);
    }
    auto it = ours.find(name + "/tsdf");
    if (std::isfinite(best) && it != ours.end() && it->second > 0) {
      report.Add(name, "telemesh", "speedup_vs_open3d", best / it->second, "x", "tsdf");
    }
  }
  const fs::path pcl = PclPeerPath();
  if (!pcl.empty() && fs::exists(pcl)) {
    const fs::path meshes = tmp / "pcl-ofm";
    fs::create_directories(meshes, ec);
    const PeerRun run =
        RunPeer(fmt::format("{} --list {} --method ofm --angle-deg {} --warmup 1 --save-sets {} "
                            "--mesh-dir {}",
                            pcl.string(), list_path.string(), defaults.organized.min_edge_angle_deg,
                            JoinSets(ks), meshes.string()),
                false, tmp / "pcl.log");
    if (run.ok) {
      held_out_of(run, "uva-person/organized", "pcl", "OrganizedFastMesh");
    } else {
      WarnPeerFailed("PCL OrganizedFastMesh", tmp / "pcl.log");
    }
  }
  fs::remove_all(tmp, ec);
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
  report.input()["studio"] = {
      {"profile", studio.profile}, {"rig", studio.rig},
      {"motion", "wave"},          {"noise", studio.noise},
      {"frames", frames},          {"evaluated_frames", capture->evaluated.size()}};

  const std::vector<MethodCase> cases = {
      {pipeline::SurfaceMethod::kTsdf, 0.01f},
      {pipeline::SurfaceMethod::kTsdf, 0.005f},
      {pipeline::SurfaceMethod::kOccupancy, 0.01f},
      {pipeline::SurfaceMethod::kOccupancy, 0.005f},
      {pipeline::SurfaceMethod::kHoppe, 0.01f},
      {pipeline::SurfaceMethod::kHoppe, 0.005f},
      {pipeline::SurfaceMethod::kOrganized, 0.01f},
      {pipeline::SurfaceMethod::kHoppe, 0.01f, pipeline::HoppeNormals::kKnnTree},
      {pipeline::SurfaceMethod::kOrganized, 0.01f, pipeline::HoppeNormals::kGrid, false},
      // Like for like with the peers' raw meshes (their "small components removed" rows are
      // the other pair).
      {pipeline::SurfaceMethod::kTsdf, 0.01f, pipeline::HoppeNormals::kGrid, true, false},
      {pipeline::SurfaceMethod::kTsdf, 0.005f, pipeline::HoppeNormals::kGrid, true, false},
  };
  Progress progress("bench telepresence", static_cast<std::int64_t>(cases.size()) + 2);
  std::int64_t done = 0;
  std::map<std::string, double> ours;  // fusion + extraction by "method/voxel", for the peers
  for (const MethodCase& c : cases) {
    pipeline::CaptureConfig config;
    c.Apply(config);
    if (c.method == pipeline::SurfaceMethod::kOccupancy) config.cleanup.taubin_iterations = 5;
    const std::string name =
        c.method == pipeline::SurfaceMethod::kOrganized
            ? "studio/organized"
            : fmt::format("studio/{}mm", static_cast<int>(c.voxel_m * 1000 + 0.5f));
    ours[fmt::format("{}/{}", VariantName(config), VoxelName(c.voxel_m))] =
        RunCase(name, *capture, config, pool, report, true);
    progress.Update(++done);
  }
  if (options.peers) RunStudioPeers(*capture, ours, options.quick, pool, report);

  // Seed 002's setting: one ZED Mini placed as a webcam on a monitor (1.15 m in front, at eye
  // level, head to hips in view: about 105K foreground points, seed 002 Table I), occupancy, speed
  // only.
  sim::StudioConfig desk;
  desk.rig = "desk";
  desk.profile = "zed-mini";
  desk.color = sim::ColorMode::kNone;
  auto upper = RenderStudio(desk, options.quick ? 12 : 100, 0, pool);
  if (!upper) return Fail(upper.error());
  report.input()["desk"] = {
      {"profile", desk.profile},
      {"rig", desk.rig},
      {"frames", upper->sets.size()},
      {"scene",
       "one 1.75 m person waving, the camera as a webcam on a monitor: 1.15 m in front, "
       "1.6 m high, aimed at 1.45 m (head to hips; ~105K foreground points as seed 002 "
       "Table I)"}};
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
  if (const int rc = RunBenchTelepresenceCalibration(options, pool, report); rc != kExitOk)
    return rc;
  AddPublished(report);
  report.Add("all", "telemesh", "peak_rss_mb", PeakRssMb(), "MiB");
  return kExitOk;
}

}  // namespace telemesh::app
