// bench telepresence: the capture pipeline per frame on the simulated studio (Kinect v2
// front/back, noise on, wave) for every surface method at 5 mm and 1 cm, against the person's exact
// surface (whole, and the part the cameras see); and one ZED Mini upper body (seed 002's setting)
// with the occupancy method. Median over the frames; the published seed figures go beside ours.
// With --peers, Open3D's ScalableTSDFVolume and VoxelBlockGrid and PCL's OrganizedFastMesh /
// MarchingCubesHoppe mesh exactly the depth our pipeline fused (bench/peers/), scored with the same
// metrics (docs/telepresence.md, "Peers").
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>

#include <fmt/format.h>

#include "telemesh/core/bvh.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/harness/internal/telepresence.hpp"
#include "telemesh/harness/peers.hpp"
#include "telemesh/harness/scoring.hpp"
#include "telemesh/harness/studio_truth.hpp"
#include "telemesh/harness/weld.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::harness {
namespace {

namespace fs = std::filesystem;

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

// Every surface method and variant the suite runs, in report order; occupancy at 5 mm only where
// `occupancy_5mm` (the real-person pairs leave it out).
std::vector<MethodCase> SurfaceCases(bool occupancy_5mm) {
  std::vector<MethodCase> cases = {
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
  if (occupancy_5mm) cases.insert(cases.begin() + 3, {pipeline::SurfaceMethod::kOccupancy, 0.005f});
  return cases;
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
constexpr std::size_t kMinComponentTriangles = pipeline::CleanupConfig{}.min_component_triangles;

// A peer that did not run: warned, and noted in config.peer_failures.
void NoteFailure(const SuiteContext& ctx, BenchReport& report, const std::string& case_name,
                 const std::string& system, const std::string& variant, const Error& error) {
  WarnPeerFailed(ctx, fmt::format("{} {} ({})", system, variant, case_name), error);
  nlohmann::json& failures = report.config()["peer_failures"];
  if (!failures.is_array()) failures = nlohmann::json::array();
  failures.push_back(
      {{"case", case_name}, {"system", system}, {"variant", variant}, {"reason", error.message}});
}

// Scores the meshes a peer wrote for the evaluated frame sets, as extracted and cleaned.
void ScorePeer(const SuiteContext& ctx, BenchReport& report, const std::string& case_name,
               const std::string& system, const std::string& variant, const PeerRun& run,
               const StudioCapture& capture) {
  const Parallel& pool = ctx.pool;
  ScoreSum raw, cleaned;
  for (std::size_t e = 0; e < capture.evaluated.size(); ++e) {
    auto it = run.meshes.find(capture.evaluated[e]);
    if (it == run.meshes.end()) continue;  // not run (a time limit)
    auto ply = io::ReadPly(it->second);
    if (!ply) {
      ctx.Warn(fmt::format("bench telepresence: {}: {}", system, ply.error().message));
      continue;
    }
    raw.Add(ply->mesh, capture.truth[e], capture.visible[e], pool);
    cleaned.Add(CleanedCopy(ply->mesh, kMinComponentTriangles), capture.truth[e],
                capture.visible[e], pool);
  }
  raw.Report(report, case_name, system, variant);
  cleaned.Report(report, case_name, system, variant + kPeerCleaned);
}

// Open3D ScalableTSDFVolume and VoxelBlockGrid (fresh per frame set) at both voxels, both malloc
// settings, and the PCL peer's OrganizedFastMesh and MarchingCubesHoppe, on the studio frames.
// `ours` holds our fusion-plus-extraction medians by "method/voxel" for the speed-ups.
void RunStudioPeers(const SuiteContext& ctx, const StudioCapture& capture,
                    const std::map<std::string, double>& ours, BenchReport& report) {
  const Parallel& pool = ctx.pool;
  const bool quick = ctx.options.quick;
  const fs::path dir = fs::temp_directory_path() / fmt::format("telemesh-bench-peers-{}", getpid());
  std::error_code ec;
  fs::create_directories(dir / "meshes", ec);
  const fs::path list_path = dir / "cameras.txt";
  ctx.Info(
      fmt::format("bench telepresence: exporting the fused depth of {} frame sets for the peers",
                  capture.sets.size()));
  {
    pipeline::CaptureConfig config;  // depth clean-up and masks are the same for every method
    pipeline::CapturePipeline pipe(capture.rig, config);
    std::ofstream list(list_path);
    list << "# set camera depth_png fx fy cx cy width height units_per_m T_world_cam(4x4)\n";
    for (std::size_t i = 0; i < capture.sets.size(); ++i) {
      if (auto st = ExportSet(pipe, capture.rig, capture.sets[i], i, pool, dir, list); !st) {
        ctx.Warn(fmt::format("bench telepresence: peers skipped: {}", st.error().message));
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

  // Open3D: a fresh volume per frame set, each volume in its own process (docs/benchmarks.md,
  // "Machine and peer facts"): the legacy ScalableTSDFVolume, and VoxelBlockGrid as shipped and
  // with the half-pixel shift corrected.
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
        ctx.Info(fmt::format("bench telepresence: {} open3d {}", case_name, variant));
        const fs::path meshes =
            dir / "meshes" / fmt::format("open3d-{}-{}", v.arg, VoxelName(voxel));
        fs::create_directories(meshes, ec);
        const auto peer =
            RunPeer(Open3dCommand(ctx.options.source_dir, list_path, voxel, defaults,
                                  pool.threads(), tuned ? "" : evaluated, meshes, v.arg),
                    tuned, dir / "open3d.log");
        if (!peer) {
          NoteFailure(ctx, report, case_name, "open3d", variant, peer.error());
          break;
        }
        const PeerRun& run = *peer;
        const double t = ReportPeerTimes(report, case_name, "open3d", variant, run);
        auto [it, added] = best.emplace(v.ratio, t);
        if (!added) it->second = std::min(it->second, t);
        if (!tuned) ScorePeer(ctx, report, case_name, "open3d", variant, run, capture);
      }
    }
    auto it = ours.find("tsdf/" + VoxelName(voxel));
    if (it == ours.end() || !(it->second > 0)) continue;
    for (const auto& [metric, theirs] : best) {
      report.Add(case_name, "telemesh", metric, theirs / it->second, "x", "tsdf");
    }
  }

  // PCL: OrganizedFastMesh on every frame set, MarchingCubesHoppe on the evaluated ones.
  const fs::path pcl = ctx.options.pcl_peer;
  if (pcl.empty() || !fs::exists(pcl)) {
    ctx.Warn(fmt::format(
        "bench telepresence: PCL peer skipped: {} not built (libpcl-dev was not found at build "
        "time; scripts/setup --peers installs it)",
        pcl.empty() ? std::string("telemesh_pcl_mesh") : pcl.string()));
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
      ctx.Info(fmt::format("bench telepresence: studio/organized pcl {}", variant));
      const fs::path meshes = dir / "meshes" / "pcl-ofm";
      fs::create_directories(meshes, ec);
      const std::string cmd = fmt::format(
          "{} --list {} --method ofm --angle-deg {} --warmup 3{}", pcl.string(), list_path.string(),
          pipeline::CaptureConfig{}.organized.min_edge_angle_deg,
          tuned ? std::string()
                : fmt::format(" --save-sets {} --mesh-dir {}", evaluated, meshes.string()));
      const auto peer = RunPeer(cmd, tuned, dir / "pcl.log");
      if (!peer) {
        NoteFailure(ctx, report, "studio/organized", "pcl", variant, peer.error());
        break;
      }
      const PeerRun& run = *peer;
      best = std::min(best, ReportPeerTimes(report, "studio/organized", "pcl", variant, run));
      if (!tuned) ScorePeer(ctx, report, "studio/organized", "pcl", variant, run, capture);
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
      ctx.Info(fmt::format("bench telepresence: {} pcl {} ({} points, {} s limit)", case_name,
                           variant, hoppe_points, hoppe_limit_s));
      const fs::path meshes = dir / "meshes" / fmt::format("pcl-hoppe-{}", VoxelName(voxel));
      fs::create_directories(meshes, ec);
      const std::string cmd = fmt::format(
          "{} --list {} --method hoppe --voxel {} --points {} --time-limit {} --warmup 0 --sets "
          "{}{}",
          pcl.string(), list_path.string(), voxel, hoppe_points, hoppe_limit_s, evaluated,
          tuned ? std::string()
                : fmt::format(" --save-sets {} --mesh-dir {}", evaluated, meshes.string()));
      const auto peer = RunPeer(cmd, tuned, dir / "pcl.log");
      if (!peer) {
        NoteFailure(ctx, report, case_name, "pcl", variant, peer.error());
        break;
      }
      const PeerRun& run = *peer;
      best = std::min(best, ReportPeerTimes(report, case_name, "pcl", variant, run));
      if (run.json.contains("points")) {
        report.Add(case_name, "pcl", "points",
                   Summarize(run.json["points"].get<std::vector<double>>()).median, "", variant);
        report.Add(case_name, "pcl", "full_points",
                   Summarize(run.json["full_points"].get<std::vector<double>>()).median, "",
                   variant);
      }
      report.Add(case_name, "pcl", "frames_run", static_cast<double>(run.sets.size()), "", variant);
      if (!tuned) ScorePeer(ctx, report, case_name, "pcl", variant, run, capture);
    }
    speedup(case_name, "hoppe/" + VoxelName(voxel), best);
  }
  fs::remove_all(dir, ec);
}

// The real person (uva_kinect_person_360, one Kinect, the subject turning): frames k and k + 50 as
// a front/back rig through their poses; the masked points of frame k + 25 (a side view neither
// camera saw) against each method's mesh.
}  // namespace

Expected<std::vector<RealPersonPair>> LoadRealPersonPairs(const SuiteOptions& options,
                                                          const std::vector<std::size_t>& starts) {
  const std::filesystem::path dir =
      std::filesystem::path(options.data_dir) / "uva_kinect_person_360";
  auto source = io::OpenSource(dir);
  if (!source) return Unexpected(source.error());
  std::vector<FrameSet> all;
  FrameSet set;
  while (all.size() < 100) {
    auto more = (*source)->Next(set);
    if (!more) return Unexpected(more.error());
    if (!*more) break;
    if (!set.T_world_rig_gt || set.frames.empty()) continue;
    all.push_back(set);
  }
  const SensorCalibration& cam = (*source)->rig().sensors.at(0);
  // Per k: the front/back rig of frames k and k + 50, and the held-out view's masked points in the
  // world.
  std::vector<RealPersonPair> pairs;
  for (std::size_t k : starts) {
    if (k + 50 >= all.size()) continue;
    RealPersonPair& p = pairs.emplace_back();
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
  return pairs;
}

namespace {

Status RunRealPerson(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const Parallel& pool = ctx.pool;
  const std::vector<std::size_t> starts =
      options.quick ? std::vector<std::size_t>{0} : std::vector<std::size_t>{0, 10, 20};
  auto loaded = LoadRealPersonPairs(options, starts);
  if (!loaded) {
    ctx.Warn(
        fmt::format("bench telepresence: real-person case skipped: {}", loaded.error().message));
    return {};
  }
  std::vector<RealPersonPair>& pairs = *loaded;
  report.input()["real_person"] = {{"dataset", "uva_kinect_person_360"},
                                   {"rig_frames", "k, k+50"},
                                   {"held_out", "k+25"},
                                   {"k", starts}};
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

  const std::vector<MethodCase> cases = SurfaceCases(false);
  std::map<std::string, double> ours;  // fusion + extraction, median over the pairs, by case
  for (const MethodCase& c : cases) {
    HeldOut held;
    std::vector<double> fuse_mesh;
    for (const RealPersonPair& p : pairs) {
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
  if (!options.peers || pairs.empty()) return {};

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
    for (const RealPersonPair& p : pairs) {
      pipeline::CapturePipeline pipe(p.rig, pipeline::CaptureConfig{});
      if (auto st = ExportSet(pipe, p.rig, p.set, p.k, pool, tmp, list); !st) {
        ctx.Warn(
            fmt::format("bench telepresence: real-person peers skipped: {}", st.error().message));
        fs::remove_all(tmp, ec);
        return {};
      }
      ks.push_back(p.k);
    }
  }
  // A peer's held-out distances, as extracted and cleaned like ours (kPeerCleaned).
  const auto held_out_of = [&](const PeerRun& run, const std::string& name,
                               const std::string& system, const std::string& variant) {
    HeldOut raw, cleaned;
    for (const RealPersonPair& p : pairs) {
      auto it = run.meshes.find(p.k);
      if (it == run.meshes.end()) continue;
      auto ply = io::ReadPly(it->second);
      if (!ply) continue;
      raw.Add(ply->mesh, p.held_out, pool);
      cleaned.Add(CleanedCopy(ply->mesh, kMinComponentTriangles), p.held_out, pool);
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
      std::string cmd = Open3dCommand(options.source_dir, list_path, voxel, defaults,
                                      pool.threads(), tuned ? "" : JoinSets(ks), meshes);
      cmd.replace(cmd.find("--warmup 3"), 10, "--warmup 1");
      const auto peer = RunPeer(cmd, tuned, tmp / "open3d.log");
      if (!peer) {
        NoteFailure(ctx, report, name, "open3d", variant, peer.error());
        break;
      }
      const PeerRun& run = *peer;
      best = std::min(best, ReportPeerTimes(report, name, "open3d", variant, run));
      if (tuned) continue;
      held_out_of(run, name, "open3d", variant);
    }
    auto it = ours.find(name + "/tsdf");
    if (std::isfinite(best) && it != ours.end() && it->second > 0) {
      report.Add(name, "telemesh", "speedup_vs_open3d", best / it->second, "x", "tsdf");
    }
  }
  const fs::path pcl = options.pcl_peer;
  if (!pcl.empty() && fs::exists(pcl)) {
    const fs::path meshes = tmp / "pcl-ofm";
    fs::create_directories(meshes, ec);
    const auto peer =
        RunPeer(fmt::format("{} --list {} --method ofm --angle-deg {} --warmup 1 --save-sets {} "
                            "--mesh-dir {}",
                            pcl.string(), list_path.string(), defaults.organized.min_edge_angle_deg,
                            JoinSets(ks), meshes.string()),
                false, tmp / "pcl.log");
    if (peer) {
      ReportPeerTimes(report, "uva-person/organized", "pcl", "OrganizedFastMesh", *peer);
      held_out_of(*peer, "uva-person/organized", "pcl", "OrganizedFastMesh");
    } else {
      NoteFailure(ctx, report, "uva-person/organized", "pcl", "OrganizedFastMesh", peer.error());
    }
  }
  fs::remove_all(tmp, ec);
  return {};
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

// ratio_vs_<peer> on fuse_mesh_ms (docs/benchmarks.md: against the peer's fastest variant that
// completed on the case) for our rows of `variants`; config.ratios says which variant each was
// taken against.
void AddRatios(BenchReport& report, const std::string& peer,
               const std::vector<std::string>& variants) {
  nlohmann::json& notes = report.config()["ratios"];
  if (!notes.is_array()) notes = nlohmann::json::array();
  for (const SpeedRatio& r :
       report.AddSpeedRatios("telemesh", peer, "fuse_mesh_ms", "", variants)) {
    notes.push_back({{"case", r.case_name},
                     {"metric", "ratio_vs_" + peer},
                     {"on", "fuse_mesh_ms"},
                     {"variant", r.variant},
                     {"against", peer},
                     {"against_variant", r.against_variant},
                     {"ours_ms", r.ours},
                     {"theirs_ms", r.theirs}});
  }
}

// The studio (kinect-v2, front-back, wave, noise on, no colour) for every method at both voxels,
// with its peers; then seed 002's desk setting.
Status RunStudio(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const Parallel& pool = ctx.pool;
  const int frames = options.quick ? 12 : 100;
  const int eval_every = options.quick ? 6 : 10;

  sim::StudioConfig studio;
  studio.color = sim::ColorMode::kNone;  // the textured cases render colour (telepresence_textured)
  ctx.Info(fmt::format(
      "bench telepresence: rendering {} studio frame sets (kinect-v2, front-back, wave)", frames));
  TELEMESH_ASSIGN_OR_RETURN(const StudioCapture capture,
                            RenderStudio(studio, frames, eval_every, pool));
  report.input()["studio"] = {
      {"profile", studio.profile}, {"rig", studio.rig},
      {"motion", "wave"},          {"noise", studio.noise},
      {"frames", frames},          {"evaluated_frames", capture.evaluated.size()}};

  const std::vector<MethodCase> cases = SurfaceCases(true);
  const pipeline::CaptureConfig defaults;
  report.config()["hoppe_normals"] = {
      {"hoppe",
       "depth-grid normals: each pixel's neighbours in its depth image, turned towards "
       "the camera"},
      {"hoppe-knn-tree",
       fmt::format("tangent planes of the {} nearest neighbours (kd-tree), oriented by a minimum "
                   "spanning tree (Hoppe et al. 1992), like PCL MarchingCubesHoppe with its "
                   "NormalEstimation",
                   defaults.tangent_planes.k)}};
  const std::int64_t steps = static_cast<std::int64_t>(cases.size()) + 2;
  std::int64_t done = 0;
  std::map<std::string, double> ours;  // fusion + extraction by "method/voxel", for the peers
  for (const MethodCase& c : cases) {
    pipeline::CaptureConfig config;
    c.Apply(config);
    if (c.method == pipeline::SurfaceMethod::kOccupancy) config.cleanup.taubin_iterations = 5;
    const std::string name = c.method == pipeline::SurfaceMethod::kOrganized
                                 ? "studio/organized"
                                 : "studio/" + VoxelName(c.voxel_m);
    ours[fmt::format("{}/{}", VariantName(config), VoxelName(c.voxel_m))] =
        RunCase(name, capture, config, pool, report, {});
    ctx.Progress("bench telepresence", ++done, steps);
  }
  if (options.peers) RunStudioPeers(ctx, capture, ours, report);

  // Seed 002's setting: one ZED Mini placed as a webcam on a monitor (1.15 m in front, at eye
  // level, head to hips in view: about 105K foreground points, seed 002 Table I), occupancy, speed
  // only.
  sim::StudioConfig desk;
  desk.rig = "desk";
  desk.profile = "zed-mini";
  desk.color = sim::ColorMode::kNone;
  TELEMESH_ASSIGN_OR_RETURN(const StudioCapture upper,
                            RenderStudio(desk, options.quick ? 12 : 100, 0, pool));
  report.input()["desk"] = {
      {"profile", desk.profile},
      {"rig", desk.rig},
      {"frames", upper.sets.size()},
      {"scene",
       "one 1.75 m person waving, the camera as a webcam on a monitor: 1.15 m in front, "
       "1.6 m high, aimed at 1.45 m (head to hips; ~105K foreground points as seed 002 "
       "Table I)"}};
  for (float voxel : {0.01f, 0.005f}) {
    pipeline::CaptureConfig config;
    config.method = pipeline::SurfaceMethod::kOccupancy;
    config.voxel_m = voxel;
    RunCase("desk-zed-mini/" + VoxelName(voxel), upper, config, pool, report,
            {.accuracy = false, .texture = false, .variant = ""});
    ctx.Progress("bench telepresence", ++done, steps);
  }
  return {};
}

}  // namespace

Status RunTelepresenceSuite(const SuiteContext& ctx, BenchReport& report) {
  TELEMESH_RETURN_IF_ERROR(RunStudio(ctx, report));
  TELEMESH_RETURN_IF_ERROR(RunRealPerson(ctx, report));
  TELEMESH_RETURN_IF_ERROR(RunTelepresenceTextured(ctx, report));
  TELEMESH_RETURN_IF_ERROR(RunTelepresenceTexture(ctx, report));
  TELEMESH_RETURN_IF_ERROR(RunTelepresenceCalibration(ctx, report));
  if (ctx.options.peers) {
    // Volume methods against Open3D's TSDF volumes; the organized and both hoppe rows against
    // PCL's OrganizedFastMesh and MarchingCubesHoppe (whose time includes its kNN normals).
    AddRatios(report, "open3d", {"tsdf", "tsdf-all-components"});
    AddRatios(report, "pcl", {"organized", "organized-no-stitch", "hoppe", "hoppe-knn-tree"});
  }
  AddPublished(report);
  report.Add("all", "telemesh", "peak_rss_mb", PeakRssMb(), "MiB");
  return {};
}

}  // namespace telemesh::harness
