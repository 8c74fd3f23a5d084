// bench scan: room scanning as users compare it. Tracking (pipeline::ScanPipeline frame to model on
// 7-Scenes redkitchen and on the simulated room with Kinect v1 noise) against Open3D 0.16's RGB-D
// odometry frame to frame; the map engine's integration alone and its meshing (dirty blocks per
// frame, full extraction) against Open3D's volumes; the scanner's map of the simulated room scored
// against the room's exact surface, beside Open3D's fusion of the same frames.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/core/bvh.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/eval/trajectory_metrics.hpp"
#include "telemesh/harness/internal/fusion.hpp"
#include "telemesh/harness/internal/room.hpp"
#include "telemesh/harness/peers.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/meshing/marching_cubes.hpp"
#include "telemesh/pipeline/scan.hpp"
#include "telemesh/sim/room_scan.hpp"
#include "telemesh/sim/scene.hpp"

namespace telemesh::harness {
// Named: the harness builds as one unity source, where the other suites' anonymous helpers are
// visible too.
namespace scan_suite {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kDataset = "7scenes_redkitchen_tsdf500";
constexpr const char* kProfile = "kinect-v1";
constexpr double kFps = 30.0;
constexpr float kMaxDepthM = 4.0f;  // the scanner's default range, and Kinect v1's
// Open3D's legacy odometry takes 1-3 s per 640x480 pair on this machine: it tracks a leading slice
// of the 7-Scenes frames, and telemesh's figures on the same slice stand beside it.
constexpr int kPeerOdometryFrames = 40;
// The memory case's floor scan: indoor depth to 3 m, blocks beyond the smallest radius that covers
// it (depth at the image corner + truncation + 0.75 m) on disk.
constexpr double kFloorDepthM = 3.0;
constexpr double kFloorSwapRadiusM = 5.5;

// The frames Open3D's odometry tracks: the first kPeerOdometryFrames (quick: 10) of `n`.
std::size_t PeerSlice(std::size_t n, bool quick) {
  return std::min<std::size_t>(n, quick ? 10 : kPeerOdometryFrames);
}

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

std::string VoxelName(float voxel_m) {
  return voxel_m >= 0.0095f ? fmt::format("{:.0f}cm", 100 * voxel_m)
                            : fmt::format("{:.0f}mm", 1000 * voxel_m);
}

std::string Verdict(bool met) { return met ? "met" : "missed"; }

void WarnPeer(const SuiteContext& ctx, const std::string& what, const Error& error) {
  ctx.Warn(fmt::format(
      "bench scan: {} did not run or failed: {} (scripts/setup --peers installs Open3D)", what,
      error.message));
}

// 7-Scenes frames with colour and reference poses; FusionFrames keeps the depth PNG paths for the
// peers, `color_paths` the colour images'.
struct Sequence {
  FusionFrames frames;
  std::vector<ColorImage> color;
  std::vector<std::string> color_paths;
};

Expected<Sequence> Load7Scenes(const fs::path& dir, int count) {
  TELEMESH_ASSIGN_OR_RETURN(auto source, io::OpenSource(dir));
  Sequence s;
  const SensorCalibration& cam = source->rig().sensors.at(0);
  s.frames.intrinsics = cam.depth_camera.intrinsics;
  FrameSet set;
  while (static_cast<int>(s.frames.depth.size()) < count) {
    TELEMESH_ASSIGN_OR_RETURN(bool more, source->Next(set));
    if (!more) break;
    if (!set.T_world_rig_gt || set.frames.empty()) continue;
    s.frames.depth.push_back(set.frames[0].depth);
    s.color.push_back(set.frames[0].color);
    s.frames.T_world_cam.push_back(*set.T_world_rig_gt * cam.T_rig_depth);
    s.frames.depth_paths.push_back(
        (dir / fmt::format("frame-{:06d}.depth.png", set.index)).string());
    s.color_paths.push_back((dir / fmt::format("frame-{:06d}.color.jpg", set.index)).string());
  }
  if (s.frames.depth.size() < 3) {
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: {} frames with poses, need at least 3",
                                                       dir.string(), s.frames.depth.size()));
  }
  return s;
}

pipeline::ScanConfig ScanAt(float voxel_m, bool track, int mesh_every, bool color) {
  pipeline::ScanConfig c;
  c.tsdf.voxel_m = voxel_m;
  c.tsdf.truncation_m = 4 * voxel_m;  // the scanner's band: 4 voxels
  c.tsdf.max_depth_m = kMaxDepthM;
  c.track = track;
  c.mesh_every = mesh_every;
  c.color = color;
  return c;
}

// One pass of the scanner over frames; per frame (the first has no tracking) its times.
struct ScanRun {
  std::vector<Transform3d> poses;
  std::vector<double> raycast_ms;                           // the map's raycast (frames 1..)
  std::vector<double> track_ms;                             // raycast + tracking (frames 1..)
  std::vector<double> track_integrate_ms;                   // + integration (frames 1..)
  std::vector<double> integrate_ms, mesh_ms, dirty_blocks;  // every frame
  std::size_t lost = 0;
};

// Feeds frame i (depth, colour or empty) to `scan`: with the reference pose when the scan does not
// track, else only the first frame's.
Status Feed(pipeline::ScanPipeline& scan, const DepthImage& depth, const ColorImage& color,
            const Transform3d& T_world_cam, std::size_t i, ScanRun& run) {
  const bool pose = i == 0 || !scan.config().track;
  TELEMESH_ASSIGN_OR_RETURN(
      const pipeline::ScanFrameResult r,
      scan.Process(depth, color, pose ? std::optional<Transform3d>(T_world_cam) : std::nullopt));
  run.poses.push_back(r.T_world_cam);
  if (i > 0 && scan.config().track) {
    run.raycast_ms.push_back(r.raycast_ms);
    run.track_ms.push_back(r.raycast_ms + r.track_ms);
    run.track_integrate_ms.push_back(r.raycast_ms + r.track_ms + r.integrate_ms);
  }
  run.integrate_ms.push_back(r.integrate_ms);
  run.mesh_ms.push_back(r.mesh_ms);
  run.dirty_blocks.push_back(static_cast<double>(r.dirty_blocks));
  return {};
}

Expected<ScanRun> RunScan(const SuiteContext& ctx, const Sequence& s, pipeline::ScanPipeline& scan,
                          const std::string& label) {
  ScanRun run;
  const std::size_t n = s.frames.depth.size();
  const ColorImage none;
  for (std::size_t i = 0; i < n; ++i) {
    TELEMESH_RETURN_IF_ERROR(Feed(scan, s.frames.depth[i], scan.config().color ? s.color[i] : none,
                                  s.frames.T_world_cam[i], i, run));
    if (i % 20 == 0 || i + 1 == n) {
      ctx.Progress(label, static_cast<std::int64_t>(i + 1), static_cast<std::int64_t>(n));
    }
  }
  run.lost = scan.lost_frames();
  return run;
}

// ATE (rigidly aligned, as the TUM benchmark) and RPE over one frame of the first `n` poses.
Expected<eval::TrajectoryMetrics> Score(const std::vector<Transform3d>& estimate,
                                        const std::vector<Transform3d>& reference, std::size_t n) {
  std::vector<eval::TimedPose> est, ref;
  for (std::size_t i = 0; i < std::min({n, estimate.size(), reference.size()}); ++i) {
    est.push_back({static_cast<double>(i) / kFps, estimate[i]});
    ref.push_back({static_cast<double>(i) / kFps, reference[i]});
  }
  eval::TrajectoryConfig tc;
  tc.alignment = eval::Alignment::kRigid;
  tc.rpe_delta_frames = 1;
  return eval::CompareTrajectories(est, ref, tc);
}

void AddTrajectory(BenchReport& report, const std::string& case_name, const std::string& system,
                   const std::string& variant, const eval::TrajectoryMetrics& m, double lost) {
  report.Add(case_name, system, "ate_rmse_m", m.ate_rmse_m, "m", variant);
  report.Add(case_name, system, "rpe_trans_m", m.rpe_trans_rmse_m, "m", variant);
  report.Add(case_name, system, "rpe_rot_deg", m.rpe_rot_rmse_deg, "deg", variant);
  report.Add(case_name, system, "lost_frames", lost, "frames", variant);
}

// Tracking times of frames [1, n): ms_per_frame is the tracking (raycast of the map and frame to
// model alignment), track_integrate_ms adds the map's integration.
void AddTrackTimes(BenchReport& report, const std::string& case_name, const std::string& variant,
                   const ScanRun& run, std::size_t n) {
  const std::size_t k = std::min(n > 0 ? n - 1 : 0, run.track_ms.size());
  const auto end = static_cast<std::ptrdiff_t>(k);
  const std::vector<double> track(run.track_ms.begin(), run.track_ms.begin() + end);
  const std::vector<double> both(run.track_integrate_ms.begin(),
                                 run.track_integrate_ms.begin() + end);
  report.AddFrameTimes(case_name, "telemesh", track, variant);
  const SampleStats s = Summarize(both);
  report.Add(case_name, "telemesh", "track_integrate_ms", s.median, "ms", variant);
  report.Add(case_name, "telemesh", "track_integrate_ms_p90", s.p90, "ms", variant);
  const std::vector<double> raycast(run.raycast_ms.begin(), run.raycast_ms.begin() + end);
  report.Add(case_name, "telemesh", "raycast_ms", Summarize(raycast).median, "ms", variant);
}

// --- Open3D runners ---------------------------------------------------------------------------

struct OdometryRun {
  std::vector<double> ms;
  std::vector<Transform3d> T_first_cam;
  std::size_t failed = 0;
};

Expected<OdometryRun> ParseOdometry(const std::string& text, std::size_t frames) {
  const auto j = nlohmann::json::parse(text, nullptr, false);
  const auto bad = [&](const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, "open3d_odometry.py output: " + what);
  };
  if (j.is_discarded() || !j.is_object()) return bad("not a JSON object");
  if (!j.contains("ms_per_pair") || !j["ms_per_pair"].is_array()) {
    return bad("\"ms_per_pair\" is missing or not an array");
  }
  if (!j.contains("T_first_cam") || !j["T_first_cam"].is_array()) {
    return bad("\"T_first_cam\" is missing or not an array");
  }
  OdometryRun run;
  for (const auto& v : j["ms_per_pair"]) {
    if (!v.is_number()) return bad("\"ms_per_pair\" holds a value that is not a number");
    run.ms.push_back(v.get<double>());
  }
  for (const auto& T : j["T_first_cam"]) {
    if (!T.is_array() || T.size() != 16) return bad("a pose of \"T_first_cam\" is not 16 numbers");
    Eigen::Matrix4d M;
    for (int k = 0; k < 16; ++k) {
      if (!T[static_cast<std::size_t>(k)].is_number()) return bad("a pose holds a non-number");
      M(k / 4, k % 4) = T[static_cast<std::size_t>(k)].get<double>();
    }
    run.T_first_cam.push_back(Transform3d::FromMatrix(M));
  }
  if (run.T_first_cam.size() != frames || run.ms.size() + 1 != frames) {
    return bad(fmt::format("{} poses and {} pair times for {} frames", run.T_first_cam.size(),
                           run.ms.size(), frames));
  }
  if (j.contains("failed") && j["failed"].is_array()) run.failed = j["failed"].size();
  return run;
}

Expected<OdometryRun> RunOpen3dOdometry(const SuiteContext& ctx, const Sequence& s,
                                        const fs::path& list, std::size_t frames,
                                        const char* jacobian, bool tuned, const fs::path& log) {
  const PinholeIntrinsics& k = s.frames.intrinsics;
  const std::string cmd = fmt::format(
      "OMP_NUM_THREADS={} /usr/bin/python3 {}/bench/peers/open3d_odometry.py --list {} --fx {} "
      "--fy {} --cx {} --cy {} --width {} --height {} --depth-scale {} --depth-max {} "
      "--jacobian {} --frames {}",
      ctx.pool.threads(), ctx.options.source_dir, list.string(), k.fx, k.fy, k.cx, k.cy, k.width,
      k.height, s.frames.depth[0].units_per_m, kMaxDepthM, jacobian, frames);
  const std::optional<std::string> out = RunCapture(
      fmt::format("{}{} 2>{}", tuned ? std::string(kMallocTuned) + " " : "", cmd, log.string()));
  if (!out) {
    const std::string last = LastLogLine(log);
    return MakeError(ErrorCode::kIo, fmt::format("open3d_odometry.py did not complete: {}",
                                                 last.empty() ? "no message" : last));
  }
  return ParseOdometry(*out, frames);
}

struct TsdfRun {
  std::vector<double> integrate_ms;
  double extract_ms = 0;
  TriangleMesh mesh;
};

// bench/peers/open3d_tsdf.py on a frame list (WriteFusionFrameList) at our voxel, truncation and
// range; the mesh is read back when `keep_mesh`.
Expected<TsdfRun> RunOpen3dTsdf(const SuiteContext& ctx, const FusionFrames& frames,
                                const fs::path& list, float voxel_m, const char* volume, bool tuned,
                                bool keep_mesh, const fs::path& scratch) {
  const PinholeIntrinsics& k = frames.intrinsics;
  const fs::path mesh = scratch / fmt::format("open3d-{}-{}.ply", volume, getpid());
  const fs::path log = scratch / "open3d-tsdf.log";
  const std::string cmd = fmt::format(
      "{}OMP_NUM_THREADS={} /usr/bin/python3 {}/bench/peers/open3d_tsdf.py --frames {} --fx {} "
      "--fy {} --cx {} --cy {} --width {} --height {} --voxel {} --trunc {} --depth-scale {} "
      "--depth-max {} --volume {} --mesh-out {} 2>{}",
      tuned ? std::string(kMallocTuned) + " " : "", ctx.pool.threads(), ctx.options.source_dir,
      list.string(), k.fx, k.fy, k.cx, k.cy, k.width, k.height, voxel_m, 4 * voxel_m,
      frames.depth[0].units_per_m, kMaxDepthM, volume, mesh.string(), log.string());
  const std::optional<std::string> out = RunCapture(cmd);
  std::error_code ec;
  if (!out) {
    fs::remove(mesh, ec);
    const std::string last = LastLogLine(log);
    return MakeError(ErrorCode::kIo, fmt::format("open3d_tsdf.py --volume {} did not complete: {}",
                                                 volume, last.empty() ? "no message" : last));
  }
  const auto j = nlohmann::json::parse(*out, nullptr, false);
  if (j.is_discarded() || !j.contains("ms_per_frame") || !j["ms_per_frame"].is_array() ||
      !j.contains("extract_ms") || !j["extract_ms"].is_number()) {
    fs::remove(mesh, ec);
    return MakeError(ErrorCode::kCorrupt,
                     "open3d_tsdf.py output: not an object with ms_per_frame and extract_ms");
  }
  TsdfRun run;
  for (const auto& v : j["ms_per_frame"]) {
    if (v.is_number()) run.integrate_ms.push_back(v.get<double>());
  }
  run.extract_ms = j["extract_ms"].get<double>();
  if (keep_mesh) {
    auto ply = io::ReadPly(mesh);
    if (ply) run.mesh = std::move(ply->mesh);
  }
  fs::remove(mesh, ec);
  return run;
}

// --- Map accuracy ------------------------------------------------------------------------------

// fscore_1cm, precision and recall at 1 cm, fscore_5mm, chamfer_mm, accuracy_mm, completeness_mm
// of `mesh` against the room: samples of the mesh to its exact triangles, samples of the seen part
// to the mesh (the distances of surface_metrics.hpp). An empty mesh scores 0.
void AddMapAccuracy(BenchReport& report, const std::string& case_name, const std::string& system,
                    const std::string& variant, const TriangleMesh& mesh,
                    const TriangleBvh& truth_bvh, const PointCloud& seen_samples,
                    std::size_t samples, const Parallel& pool) {
  if (mesh.triangles.empty()) {
    report.Add(case_name, system, "fscore_1cm", 0, "", variant);
    return;
  }
  const std::vector<double> thresholds_m = {0.005, 0.01};
  const TriangleBvh mesh_bvh(mesh);
  const PointCloud mesh_samples = eval::SampleSurface(mesh, samples, 1);
  const std::vector<float> p2t = eval::DistancesToSurface(mesh_samples.positions, truth_bvh, pool);
  const std::vector<float> t2p = eval::DistancesToSurface(seen_samples.positions, mesh_bvh, pool);
  const eval::SurfaceMetrics m = eval::MetricsFromDistances(p2t, t2p, thresholds_m);
  report.Add(case_name, system, "fscore_1cm", m.scores[1].fscore, "", variant);
  report.Add(case_name, system, "precision", m.scores[1].precision, "", variant);
  report.Add(case_name, system, "recall", m.scores[1].recall, "", variant);
  report.Add(case_name, system, "fscore_5mm", m.scores[0].fscore, "", variant);
  report.Add(case_name, system, "chamfer_mm", 1000 * m.chamfer_m, "mm", variant);
  report.Add(case_name, system, "accuracy_mm", 1000 * m.accuracy_mean_m, "mm", variant);
  report.Add(case_name, system, "completeness_mm", 1000 * m.completeness_mean_m, "mm", variant);
  report.Add(case_name, system, "triangles", static_cast<double>(mesh.num_triangles()), "",
             variant);
}

// --- Cases -------------------------------------------------------------------------------------

// Case 1 on 7-Scenes: the scanner tracking at 2 cm and 1 cm; with peers, Open3D's odometry on a
// leading slice, with telemesh's figures on the same slice beside it.
Status Tracking7Scenes(const SuiteContext& ctx, const Sequence& s, const fs::path& scratch,
                       BenchReport& report) {
  const bool quick = ctx.options.quick;
  const std::size_t n = s.frames.depth.size();
  const std::size_t slice = PeerSlice(n, quick);
  const std::string case_name = "7scenes_track";
  const std::string slice_case = fmt::format("7scenes_track_first{}", slice);
  for (const float voxel : {0.02f, 0.01f}) {
    const std::string variant = VoxelName(voxel);
    ctx.Info(fmt::format("bench scan: {} telemesh {} ({} frames)", case_name, variant, n));
    const pipeline::ScanConfig config = ScanAt(voxel, true, 0, true);
    pipeline::ScanPipeline scan(config, s.frames.intrinsics, ctx.pool);
    TELEMESH_ASSIGN_OR_RETURN(const ScanRun run, RunScan(ctx, s, scan, "scan track " + variant));
    TELEMESH_ASSIGN_OR_RETURN(const auto m, Score(run.poses, s.frames.T_world_cam, n));
    AddTrajectory(report, case_name, "telemesh", variant, m, static_cast<double>(run.lost));
    AddTrackTimes(report, case_name, variant, run, n);
    const double both = report.Find(case_name, "telemesh", "track_integrate_ms", variant)->value;
    const double bound = voxel > 0.015f ? 15.0 : 30.0;
    ctx.Info(fmt::format(
        "bench scan: {} telemesh {}: ATE {:.1f} mm (target <= 30 mm: {}), RPE {:.2f} mm {:.3f} "
        "deg per frame, {} lost, tracking+integration {:.2f} ms (target <= {:.0f} ms: {})",
        case_name, variant, 1000 * m.ate_rmse_m, Verdict(m.ate_rmse_m <= 0.03),
        1000 * m.rpe_trans_rmse_m, m.rpe_rot_rmse_deg, run.lost, both, bound,
        Verdict(both <= bound)));
    if (ctx.options.peers) {  // the same run's first frames, for the slice Open3D tracks
      TELEMESH_ASSIGN_OR_RETURN(const auto ms, Score(run.poses, s.frames.T_world_cam, slice));
      std::size_t lost = 0;  // lost frames are those fused nowhere: count them on the slice
      for (std::size_t i = 1; i < slice; ++i) lost += run.integrate_ms[i] == 0 ? 1 : 0;
      AddTrajectory(report, slice_case, "telemesh", variant, ms, static_cast<double>(lost));
      AddTrackTimes(report, slice_case, variant, run, slice);
    }
  }
  if (!ctx.options.peers) return {};

  const fs::path list = scratch / "odometry.txt";
  {
    std::ofstream out(list);
    for (std::size_t i = 0; i < slice; ++i) {
      out << s.frames.depth_paths[i] << ' ' << s.color_paths[i] << '\n';
    }
    if (!out.flush()) {
      return MakeError(ErrorCode::kIo, fmt::format("{}: cannot write", list.string()));
    }
  }
  struct Variant {
    const char* jacobian;
    const char* name;
  };
  std::vector<std::string> failures;
  for (const Variant v :
       {Variant{"hybrid", "RGB-D odometry, hybrid"}, Variant{"color", "RGB-D odometry, colour"}}) {
    // One allocator setting: each pair's buffers are small and reused (tuned malloc did not move
    // this peer's times in a trial run); the full cost of a second pass is minutes.
    ctx.Info(fmt::format("bench scan: {} open3d {} ({} frames)", slice_case, v.name, slice));
    auto run = RunOpen3dOdometry(ctx, s, list, slice, v.jacobian, false, scratch / "odometry.log");
    if (!run) {
      WarnPeer(ctx, fmt::format("Open3D {}", v.name), run.error());
      failures.push_back(v.name);
      continue;
    }
    std::vector<Transform3d> poses;
    for (const Transform3d& T : run->T_first_cam) poses.push_back(s.frames.T_world_cam[0] * T);
    TELEMESH_ASSIGN_OR_RETURN(const auto m, Score(poses, s.frames.T_world_cam, slice));
    AddTrajectory(report, slice_case, "open3d", v.name, m, static_cast<double>(run->failed));
    report.AddFrameTimes(slice_case, "open3d", run->ms, v.name);
    ctx.Info(fmt::format("bench scan: {} open3d {}: ATE {:.1f} mm, {:.1f} ms per pair", slice_case,
                         v.name, 1000 * m.ate_rmse_m, Summarize(run->ms).median));
  }
  report.config()["peer_failures"]["tracking"] = failures;
  double best_open3d = 0;  // the lowest ATE of an Open3D variant on the slice
  for (const BenchRecord& r : report.results()) {
    if (r.case_name == slice_case && r.system == "open3d" && r.metric == "ate_rmse_m" &&
        (best_open3d == 0 || r.value < best_open3d)) {
      best_open3d = r.value;
    }
  }
  for (const char* variant : {"2cm", "1cm"}) {
    const BenchRecord* ours = report.Find(slice_case, "telemesh", "ate_rmse_m", variant);
    if (ours == nullptr || best_open3d == 0) continue;
    ctx.Info(
        fmt::format("bench scan: {} telemesh {}: ATE {:.1f} mm, Open3D's best {:.1f} mm "
                    "(target <= Open3D's: {})",
                    slice_case, variant, 1000 * ours->value, 1000 * best_open3d,
                    Verdict(ours->value <= best_open3d)));
  }
  return {};
}

// Case 1 on the simulated room: one loop (or a slice) seen by a Kinect v1 with noise, tracked at
// 2 cm.
Status TrackingRoom(const SuiteContext& ctx, BenchReport& report) {
  // 20 s, half the loop (tracking costs up to a second per frame on this machine while others
  // compile; quick: 1 s).
  const int frames = ctx.options.quick ? 30 : static_cast<int>(20 * kFps);
  sim::RoomScanConfig rc;
  rc.profile = kProfile;
  rc.seed = 1;
  rc.noise = true;
  rc.distortion = false;  // the scanner takes undistorted depth
  TELEMESH_ASSIGN_OR_RETURN(auto room, sim::RoomScan::Create(rc, ctx.pool));
  const PinholeIntrinsics K = room->profile().depth_camera.intrinsics;
  const std::string case_name = "room-kinect-v1_track";
  const std::string variant = "2cm";
  ctx.Info(
      fmt::format("bench scan: {} telemesh {} ({} frames at 30 Hz)", case_name, variant, frames));
  const pipeline::ScanConfig config = ScanAt(0.02f, true, 0, true);
  pipeline::ScanPipeline scan(config, K, ctx.pool);
  ScanRun run;
  std::vector<Transform3d> truth;
  RGBDFrame frame;
  for (int i = 0; i < frames; ++i) {
    Transform3d T_world_cam;
    TELEMESH_RETURN_IF_ERROR(room->Render(i, ctx.pool, frame, T_world_cam));
    truth.push_back(T_world_cam);
    TELEMESH_RETURN_IF_ERROR(
        Feed(scan, frame.depth, frame.color, T_world_cam, static_cast<std::size_t>(i), run));
    if (i % 20 == 0 || i + 1 == frames) ctx.Progress("scan track room", i + 1, frames);
  }
  run.lost = scan.lost_frames();
  TELEMESH_ASSIGN_OR_RETURN(const auto m,
                            Score(run.poses, truth, static_cast<std::size_t>(frames)));
  AddTrajectory(report, case_name, "telemesh", variant, m, static_cast<double>(run.lost));
  AddTrackTimes(report, case_name, variant, run, static_cast<std::size_t>(frames));
  ctx.Info(fmt::format("bench scan: {} telemesh: ATE {:.1f} mm (target <= 10 mm: {}), {} lost",
                       case_name, 1000 * m.ate_rmse_m, Verdict(m.ate_rmse_m <= 0.01), run.lost));
  report.input()["room_track"] = fmt::format(
      "the simulator's furnished room (sim::RoomScan, seed 1), hand-held {} camera with its noise "
      "model (depth lens distortion off), {} frames at 30 Hz ({} s of the 40 s loop), colour on",
      kProfile, frames, frames / kFps);
  return {};
}

// Cases 2 and 3 on 7-Scenes: integration alone at 1 cm on reference poses, the dirty-block meshing
// per frame at 2 cm, the full extraction of the 1 cm map; Open3D's volumes on the same frames.
Status MapEngine7Scenes(const SuiteContext& ctx, const Sequence& s, const fs::path& scratch,
                        BenchReport& report) {
  const std::string integrate_case = "7scenes_integrate_1cm";
  const std::string mesh_case = "7scenes_mesh_update_2cm";
  const std::string extract_case = "7scenes_extract_1cm";
  double ours_integrate = 0, ours_extract = 0;
  {
    ctx.Info(fmt::format("bench scan: {} telemesh", integrate_case));
    const pipeline::ScanConfig config = ScanAt(0.01f, false, 0, false);
    pipeline::ScanPipeline scan(config, s.frames.intrinsics, ctx.pool);
    TELEMESH_ASSIGN_OR_RETURN(const ScanRun run, RunScan(ctx, s, scan, "scan integrate"));
    report.AddFrameTimes(integrate_case, "telemesh", run.integrate_ms);
    ours_integrate = Summarize(run.integrate_ms).median;
    meshing::MarchingCubesConfig mc;
    mc.colors = false;
    const auto t0 = Clock::now();
    const TriangleMesh mesh = meshing::ExtractMesh(scan.map(), ctx.pool, {}, mc);
    ours_extract = Ms(t0, Clock::now());
    report.Add(extract_case, "telemesh", "extract_ms", ours_extract, "ms");
    report.Add(extract_case, "telemesh", "triangles", static_cast<double>(mesh.num_triangles()),
               "");
    report.Add(extract_case, "telemesh", "blocks", static_cast<double>(scan.map().num_blocks()),
               "");
  }
  {
    ctx.Info(fmt::format("bench scan: {} telemesh", mesh_case));
    const pipeline::ScanConfig config = ScanAt(0.02f, false, 1, true);
    pipeline::ScanPipeline scan(config, s.frames.intrinsics, ctx.pool);
    TELEMESH_ASSIGN_OR_RETURN(const ScanRun run, RunScan(ctx, s, scan, "scan mesh"));
    const SampleStats m = Summarize(run.mesh_ms);
    report.Add(mesh_case, "telemesh", "mesh_ms", m.median, "ms");
    report.Add(mesh_case, "telemesh", "mesh_ms_p90", m.p90, "ms");
    report.Add(mesh_case, "telemesh", "dirty_blocks", Summarize(run.dirty_blocks).median, "blocks");
    report.Add(mesh_case, "telemesh", "triangles",
               static_cast<double>(scan.meshes().Assemble().num_triangles()), "");
    ctx.Info(fmt::format("bench scan: {}: {:.2f} ms per frame, p90 {:.2f} (target <= 10 ms: {})",
                         mesh_case, m.median, m.p90, Verdict(m.median <= 10)));
  }
  ctx.Info(
      fmt::format("bench scan: {}: {:.2f} ms per frame (target <= 2 ms: {}), extraction "
                  "{:.0f} ms",
                  integrate_case, ours_integrate, Verdict(ours_integrate <= 2), ours_extract));
  if (!ctx.options.peers) return {};
  const fs::path list = scratch / "frames.txt";
  TELEMESH_RETURN_IF_ERROR(WriteFusionFrameList(s.frames, list));
  struct Variant {
    const char* volume;
    const char* name;
  };
  std::vector<std::string> failures;
  for (const Variant v :
       {Variant{"legacy", "ScalableTSDFVolume"}, Variant{"vbg", "VoxelBlockGrid"}}) {
    for (const bool tuned : {false, true}) {
      const std::string variant = fmt::format("{}{}", v.name, tuned ? ", tuned malloc" : "");
      ctx.Info(fmt::format("bench scan: {} open3d {}", integrate_case, variant));
      auto run = RunOpen3dTsdf(ctx, s.frames, list, 0.01f, v.volume, tuned, false, scratch);
      if (!run) {
        WarnPeer(ctx, "Open3D " + variant, run.error());
        failures.push_back(variant);
        continue;
      }
      report.AddFrameTimes(integrate_case, "open3d", run->integrate_ms, variant);
      report.Add(extract_case, "open3d", "extract_ms", run->extract_ms, "ms", variant);
    }
  }
  report.config()["peer_failures"]["integration"] = failures;
  return {};
}

// Case 4: the scanner's map of the simulated room on its true poses, scored against the room's
// exact surface (the part the cameras saw for recall), clean at 1 cm and with Kinect v1 noise at
// 1 cm and 5 mm; with peers, Open3D's fusion of the same frames.
Status MapAccuracyRoom(const SuiteContext& ctx, const fs::path& scratch, BenchReport& report) {
  const bool quick = ctx.options.quick;
  // As bench fusion: 300 frames at 15 Hz, half a loop (quick: 30 at 7.5 Hz).
  const int count = quick ? 30 : 300;
  const int stride = quick ? 4 : 2;
  const std::size_t samples = quick ? 50000 : 200000;
  TriangleMesh room, seen;
  std::optional<TriangleBvh> truth_bvh;
  PointCloud seen_samples;
  std::vector<std::string> failures;
  struct MapRoomCase {
    const char* name;
    bool noise;
    std::vector<float> voxels;
  };
  const MapRoomCase cases[] = {{"room", false, {0.01f}}, {"room-kinect-v1", true, {0.01f, 0.005f}}};
  for (const MapRoomCase& rc : cases) {
    sim::RoomScanConfig config;
    config.profile = kProfile;
    config.seed = 1;
    config.noise = rc.noise;
    config.distortion = false;
    TELEMESH_ASSIGN_OR_RETURN(auto scan, sim::RoomScan::Create(config, ctx.pool));
    const fs::path dir = scratch / rc.name;
    std::error_code ec;
    fs::create_directories(dir, ec);
    ctx.Info(fmt::format("bench scan: rendering {} frames of the room ({})", count,
                         rc.noise ? "Kinect v1 noise" : "exact depth"));
    TELEMESH_ASSIGN_OR_RETURN(const FusionFrames frames,
                              RenderRoomFrames(*scan, count, stride, dir, ctx.pool));
    if (!rc.noise) {  // the truth from the exact frames; the noisy scan has the same trajectory
      sim::SceneToMesh(scan->scene(), room);
      seen = RoomSeenSurface(room, frames, scan->profile().depth_camera);
      truth_bvh.emplace(room);
      seen_samples = eval::SampleSurface(seen, samples, 2);
    }
    const fs::path list = dir / "frames.txt";
    TELEMESH_RETURN_IF_ERROR(WriteFusionFrameList(frames, list));
    for (const float voxel : rc.voxels) {
      const std::string case_name = fmt::format("{}_map_{}", rc.name, VoxelName(voxel));
      ctx.Info(fmt::format("bench scan: {} telemesh", case_name));
      pipeline::ScanPipeline map(ScanAt(voxel, false, 0, false), frames.intrinsics, ctx.pool);
      for (std::size_t i = 0; i < frames.depth.size(); ++i) {
        TELEMESH_ASSIGN_OR_RETURN(
            const auto r, map.Process(frames.depth[i], ColorImage(), frames.T_world_cam[i]));
        (void)r;
      }
      meshing::MarchingCubesConfig mc;
      mc.colors = false;
      const TriangleMesh mesh = meshing::ExtractMesh(map.map(), ctx.pool, {}, mc);
      AddMapAccuracy(report, case_name, "telemesh", "", mesh, *truth_bvh, seen_samples, samples,
                     ctx.pool);
      const double f = report.Find(case_name, "telemesh", "fscore_1cm")->value;
      const double target = !rc.noise ? 0.99 : voxel > 0.0075f ? 0.95 : 0.90;
      ctx.Info(fmt::format("bench scan: {} telemesh: F@1cm {:.3f} (target >= {:.2f}: {})",
                           case_name, f, target, Verdict(f >= target)));
      if (!ctx.options.peers) continue;
      struct Variant {
        const char* volume;
        const char* name;
      };
      // Accuracy does not depend on the allocator: one run each.
      for (const Variant v : {Variant{"legacy", "ScalableTSDFVolume"},
                              Variant{"vbg-centred", "VoxelBlockGrid (cx, cy + 0.5)"}}) {
        ctx.Info(fmt::format("bench scan: {} open3d {}", case_name, v.name));
        auto run = RunOpen3dTsdf(ctx, frames, list, voxel, v.volume, false, true, scratch);
        if (!run) {
          WarnPeer(ctx, fmt::format("Open3D {} on {}", v.name, case_name), run.error());
          failures.push_back(fmt::format("{}: {}", case_name, v.name));
          continue;
        }
        AddMapAccuracy(report, case_name, "open3d", v.name, run->mesh, *truth_bvh, seen_samples,
                       samples, ctx.pool);
      }
    }
    fs::remove_all(dir, ec);
  }
  if (ctx.options.peers) report.config()["peer_failures"]["map"] = failures;
  report.input()["room_map"] = fmt::format(
      "the simulator's furnished room (sim::RoomScan, seed 1), hand-held {} camera on its true "
      "trajectory, {} frames (every {} of 30 Hz), depth lens distortion off; room_*: exact depth, "
      "room-kinect-v1_*: the {} noise model; scored against the room's exact triangles "
      "(accuracy, precision) and their part seen by every 10th frame within 4 m (completeness, "
      "recall)",
      kProfile, count, stride == 2 ? "2nd" : fmt::format("{}th", stride), kProfile);
  return {};
}

// Case 5, memory: the peak resident memory of `telemesh scan` on a large simulated floor, run in
// a child process (this program, /proc/self/exe) so that the figure is the scanner's alone, with
// the growth of its resident memory against the floor area mapped so far.
Status AddScanMemoryCase(const SuiteContext& ctx, const fs::path& scratch, BenchReport& report) {
  const double area = ctx.options.quick ? 40 : 200;
  const fs::path out = scratch / "floor";
  // One walk through every room (the floor's path is periodic), at 10 Hz.
  const std::string url = fmt::format("sim://floor?area={:.0f}&seed=1&fps=10&frames={}", area,
                                      ctx.options.quick ? 200 : 5600);
  const std::string case_name = fmt::format("floor_{:.0f}m2_2cm", area);
  // This program (the shell that runs the command would be /proc/self/exe there).
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) {
    ctx.Warn(fmt::format("bench scan: {}: cannot find this program: {}", case_name, ec.message()));
    return {};
  }
  const std::string command = fmt::format(
      "'{}' --threads {} scan '{}' --reference-poses --voxel 0.02 --max-depth {} "
      "--swap-radius {} --mesh-every 5 --out '{}' --no-progress 2>&1",
      self.string(), ctx.pool.threads(), url, kFloorDepthM, kFloorSwapRadiusM, out.string());
  ctx.Info(fmt::format("bench scan: {}: {}", case_name, url));
  const auto t0 = Clock::now();
  const std::optional<std::string> log = RunCapture(command);
  const double wall_s = Ms(t0, Clock::now()) / 1000;
  if (!log) {
    ctx.Warn(fmt::format("bench scan: {}: telemesh scan failed", case_name));
    return MakeError(ErrorCode::kInternal,
                     fmt::format("bench scan: {} failed: {}", case_name, command));
  }
  std::ifstream in(out / "stats.json");
  const nlohmann::json stats = nlohmann::json::parse(in, nullptr, false);
  if (!stats.is_object() || !stats.contains("peak_rss_mb")) {
    ctx.Warn(fmt::format("bench scan: {}: no stats from telemesh scan", case_name));
    return {};
  }
  const double peak = stats["peak_rss_mb"].get<double>();
  double mapped = 0;
  nlohmann::json samples = nlohmann::json::array();
  for (const auto& m : stats["memory"]) {
    mapped = std::max(mapped, m["footprint_xy_m2"].get<double>());
    samples.push_back({{"footprint_m2", m["footprint_xy_m2"]}, {"rss_mb", m["rss_mb"]}});
  }
  report.Add(case_name, "telemesh", "peak_rss_mb", peak, "MiB");
  // What the same process holds after one frame: the program, the simulator's floor and its
  // renderer, one frame's map.
  {
    const fs::path one = scratch / "floor-one";
    std::string single = command;
    const std::string frames_key = fmt::format("frames={}", ctx.options.quick ? 200 : 5600);
    single.replace(single.find(frames_key), frames_key.size(), "frames=1");
    single.replace(single.find(out.string()), out.string().size(), one.string());
    if (RunCapture(single)) {
      std::ifstream in1(one / "stats.json");
      const nlohmann::json s1 = nlohmann::json::parse(in1, nullptr, false);
      if (s1.is_object() && s1.contains("peak_rss_mb")) {
        report.Add(case_name, "telemesh", "first_frame_rss_mb", s1["peak_rss_mb"].get<double>(),
                   "MiB");
      }
    }
  }
  report.Add(case_name, "telemesh", "area_m2", mapped, "m2");
  report.Add(case_name, "telemesh", "ms_per_frame",
             stats["times_ms"]["frame"]["median"].get<double>(), "ms");
  report.Add(case_name, "telemesh", "blocks", stats["blocks"].get<double>(), "");
  report.Add(case_name, "telemesh", "blocks_on_disk", stats["blocks_on_disk"].get<double>(), "");
  if (!ctx.options.quick) {
    BenchRecord voxblox{case_name, "voxblox", "peak_rss_mb", 673, "MiB", true, "one room, 2 cm"};
    report.Add(voxblox);
  }
  report.config()["memory_limit_mb"] = 512;
  report.config()["memory_growth"].push_back(
      {{"label", fmt::format("{} (swap radius {} m)", case_name, kFloorSwapRadiusM)},
       {"samples", samples}});
  report.input()["floor"] = fmt::format(
      "{}: the simulator's floor of furnished rooms, about {:.0f} m², one hand-held camera walking "
      "through every room at 10 Hz; `telemesh scan` at 2 cm at the simulator's poses with depth "
      "to {} m, blocks farther than {} m on disk; the process renders the floor too; {:.0f} s",
      url, area, kFloorDepthM, kFloorSwapRadiusM, wall_s);
  ctx.Info(fmt::format("bench scan: {}: peak {:.0f} MiB over {:.0f} m² mapped (target <= 512: {})",
                       case_name, peak, mapped, Verdict(peak <= 512)));
  return {};
}

Status Run(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const fs::path dir = fs::path(options.data_dir) / kDataset;
  if (!fs::is_directory(dir)) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("{}: not found (set --data or TELEMESH_DATA)", dir.string()));
  }
  const int count = options.quick ? 30 : 500;
  ctx.Info(fmt::format("bench scan: loading {} frames of {}", count, kDataset));
  TELEMESH_ASSIGN_OR_RETURN(const Sequence s, Load7Scenes(dir, count));
  report.input()["dataset"] = kDataset;
  report.input()["frames"] = s.frames.depth.size();
  report.input()["poses"] = "reference (pose.txt): the first frame's for tracking, all otherwise";
  report.config()["max_depth_m"] = kMaxDepthM;
  report.config()["truncation_voxels"] = 4;
  report.config()["weighting"] = "depth noise (telemesh), constant (Open3D)";
  report.config()["trajectory"] =
      "ATE RMSE after a rigid alignment (TUM RGB-D), RPE RMSE over one frame; timestamps at 30 Hz";
  report.config()["times"] =
      "tracking cases: ms_per_frame is raycast of the map plus frame-to-model tracking (Open3D: "
      "one compute_rgbd_odometry call per frame pair, its images made beforehand), "
      "track_integrate_ms adds the TSDF integration; integration cases: TsdfVolume::Integrate "
      "through ScanPipeline (track off, depth only); mesh_ms: the block mesh store's update of the "
      "frame's dirty blocks";
  report.config()["targets"] = {
      {"7scenes_track",
       "ate_rmse_m <= 0.03 and <= Open3D's; track_integrate_ms <= 15 at 2 cm, "
       "<= 30 at 1 cm"},
      {"room-kinect-v1_track", "ate_rmse_m <= 0.01"},
      {"7scenes_integrate_1cm", "ms_per_frame <= 2, ratio_vs_open3d >= 5"},
      {"7scenes_mesh_update_2cm", "mesh_ms <= 10"},
      {"7scenes_extract_1cm", "ratio_vs_open3d >= 20"},
      {"room_map_1cm", "fscore_1cm >= 0.99"},
      {"room-kinect-v1_map_1cm", "fscore_1cm >= 0.95"},
      {"room-kinect-v1_map_5mm", "fscore_1cm >= 0.90"}};
  if (options.peers) {
    const std::size_t slice = PeerSlice(s.frames.depth.size(), options.quick);
    report.config()["peer_tracking_frames"] = fmt::format(
        "Open3D's odometry tracks frames 0-{} (case 7scenes_track_first{}): it takes "
        "seconds per pair here",
        slice - 1, slice);
  }

  const fs::path scratch =
      fs::temp_directory_path() / fmt::format("telemesh-bench-scan-{}", getpid());
  std::error_code ec;
  fs::create_directories(scratch, ec);
  const auto run_all = [&]() -> Status {
    TELEMESH_RETURN_IF_ERROR(Tracking7Scenes(ctx, s, scratch, report));
    TELEMESH_RETURN_IF_ERROR(MapEngine7Scenes(ctx, s, scratch, report));
    TELEMESH_RETURN_IF_ERROR(TrackingRoom(ctx, report));
    TELEMESH_RETURN_IF_ERROR(MapAccuracyRoom(ctx, scratch, report));
    return AddScanMemoryCase(ctx, scratch, report);
  };
  const Status st = run_all();
  fs::remove_all(scratch, ec);
  if (!st) return st;
  std::vector<SpeedRatio> ratios =
      report.AddSpeedRatios("telemesh", "open3d", "ms_per_frame", "", {"2cm", "1cm"});
  for (const SpeedRatio& r : report.AddSpeedRatios("telemesh", "open3d")) ratios.push_back(r);
  for (const SpeedRatio& r : report.AddSpeedRatios("telemesh", "open3d", "extract_ms")) {
    ratios.push_back(r);
  }
  for (const SpeedRatio& r : ratios) {
    const double target = r.case_name == "7scenes_integrate_1cm" ? 5
                          : r.case_name == "7scenes_extract_1cm" ? 20
                                                                 : 0;
    ctx.Info(fmt::format(
        "bench scan: {}{}: {:.1f}x faster than Open3D {} ({:.2f} against {:.2f} "
        "ms){}",
        r.case_name, r.variant.empty() ? "" : " " + r.variant, r.ratio, r.against_variant, r.ours,
        r.theirs,
        target > 0 ? fmt::format(" (target >= {:.0f}x: {})", target, Verdict(r.ratio >= target))
                   : ""));
    report.config()["ratios"][r.case_name] = r.against_variant;
  }
  report.Add("all", "telemesh", "peak_rss_mb", PeakRssMb(), "MiB");
  return {};
}

}  // namespace
}  // namespace scan_suite

Status RunScanSuite(const SuiteContext& ctx, BenchReport& report) {
  return scan_suite::Run(ctx, report);
}

}  // namespace telemesh::harness
