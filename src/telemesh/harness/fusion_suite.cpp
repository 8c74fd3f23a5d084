// bench fusion: TSDF integration and mesh extraction on real Kinect frames (7-Scenes redkitchen,
// reference poses) for telemesh and Open3D 0.16's two volumes, at 1 cm and 5 mm, with accuracy
// against a reference fusion by each system (7-Scenes has no ground-truth surface); the simulated
// room with its exact surface is in fusion_room.cpp.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/core/bvh.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"
#include "telemesh/harness/internal/fusion.hpp"
#include "telemesh/harness/peers.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/meshing/marching_cubes.hpp"

namespace telemesh::harness {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kDataset = "7scenes_redkitchen_tsdf500";
constexpr float kTruncationVoxels = 4.0f;
constexpr float kSuiteMaxDepthM = 4.0f;

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

Expected<FusionFrames> LoadFrames(const fs::path& dir, int count) {
  TELEMESH_ASSIGN_OR_RETURN(auto source, io::OpenSource(dir));
  FusionFrames f;
  const SensorCalibration& cam = source->rig().sensors.at(0);
  f.intrinsics = cam.depth_camera.intrinsics;
  FrameSet set;
  while (static_cast<int>(f.depth.size()) < count) {
    TELEMESH_ASSIGN_OR_RETURN(bool more, source->Next(set));
    if (!more) break;
    if (!set.T_world_rig_gt || set.frames.empty()) continue;
    f.depth.push_back(set.frames[0].depth);
    f.T_world_cam.push_back(*set.T_world_rig_gt * cam.T_rig_depth);
    f.depth_paths.push_back((dir / fmt::format("frame-{:06d}.depth.png", set.index)).string());
  }
  if (f.depth.empty())
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no frames with poses", dir.string()));
  return f;
}

struct Fused {
  std::vector<double> integrate_ms;
  double extract_ms = 0;
  TriangleMesh mesh;
  std::size_t blocks = 0;
};

Fused FuseTelemesh(const FusionFrames& frames, float voxel_m, const Parallel& pool,
                   float truncation_m = 0) {
  fusion::TsdfConfig cfg;
  cfg.voxel_m = voxel_m;
  cfg.truncation_m = truncation_m > 0 ? truncation_m : kTruncationVoxels * voxel_m;
  cfg.max_depth_m = kSuiteMaxDepthM;
  Fused out;
  {  // Warm-up: the first frames into a throwaway volume (page faults of the pools, TBB's threads).
    fusion::TsdfVolume warm(cfg);
    for (std::size_t i = 0; i < std::min<std::size_t>(3, frames.depth.size()); ++i) {
      (void)warm.Integrate(
          {&frames.depth[i], nullptr, frames.intrinsics, frames.T_world_cam[i], nullptr}, pool);
    }
  }
  fusion::TsdfVolume volume(cfg);
  for (std::size_t i = 0; i < frames.depth.size(); ++i) {
    const auto t0 = Clock::now();
    (void)volume.Integrate(
        {&frames.depth[i], nullptr, frames.intrinsics, frames.T_world_cam[i], nullptr}, pool);
    out.integrate_ms.push_back(Ms(t0, Clock::now()));
  }
  const auto t0 = Clock::now();
  meshing::MarchingCubesConfig mc;
  mc.colors = false;
  out.mesh = meshing::ExtractMesh(volume, pool, {}, mc);
  out.extract_ms = Ms(t0, Clock::now());
  out.blocks = volume.num_blocks();
  return out;
}

struct Open3dRun {
  std::vector<double> integrate_ms;
  double extract_ms = 0;
  fs::path mesh;
  bool ok = false;
};

Open3dRun RunOpen3d(const std::string& source_dir, const fs::path& frame_list,
                    const FusionFrames& frames, float voxel_m, float truncation_m,
                    const std::string& volume, bool tuned_malloc, int threads,
                    const fs::path& mesh_out) {
  const PinholeIntrinsics& k = frames.intrinsics;
  std::string cmd = fmt::format(
      "{}OMP_NUM_THREADS={} /usr/bin/python3 {}/bench/peers/open3d_tsdf.py --frames {} --fx {} "
      "--fy {} --cx {} "
      "--cy {} --width {} --height {} --voxel {} --trunc {} --depth-scale {} --depth-max {} "
      "--volume {} "
      "--mesh-out {} 2>/dev/null",
      tuned_malloc ? std::string(kMallocTuned) + " " : "", threads, source_dir, frame_list.string(),
      k.fx, k.fy, k.cx, k.cy, k.width, k.height, voxel_m, truncation_m, frames.depth[0].units_per_m,
      kSuiteMaxDepthM, volume, mesh_out.string());
  Open3dRun run;
  const std::optional<std::string> out = RunCapture(cmd);
  if (!out) return run;
  const auto j = nlohmann::json::parse(*out, nullptr, false);
  if (j.is_discarded() || !j.contains("ms_per_frame")) return run;
  run.integrate_ms = j["ms_per_frame"].get<std::vector<double>>();
  run.extract_ms = j["extract_ms"].get<double>();
  run.mesh = mesh_out;
  run.ok = true;
  return run;
}

}  // namespace

void AddFusionAccuracy(BenchReport& report, const std::string& case_name, const std::string& system,
                       const std::string& variant, const TriangleMesh& mesh,
                       std::span<const FusionReference> references, std::size_t samples,
                       const Parallel& pool) {
  if (mesh.triangles.empty()) return;
  const std::vector<double> thresholds_m = {0.005, 0.01};
  const TriangleBvh mesh_bvh(mesh);
  // Samples of the prediction to the reference, of the reference's seen part to the prediction:
  // eval::CompareMeshes when both are the same surface (same seeds).
  const PointCloud mesh_samples = eval::SampleSurface(mesh, samples, 1);
  for (const FusionReference& ref : references) {
    const TriangleBvh surface_bvh(*ref.surface);
    const PointCloud seen_samples = eval::SampleSurface(*ref.seen, samples, 2);
    const std::vector<float> p2r =
        eval::DistancesToSurface(mesh_samples.positions, surface_bvh, pool);
    const std::vector<float> r2p = eval::DistancesToSurface(seen_samples.positions, mesh_bvh, pool);
    const eval::SurfaceMetrics m = eval::MetricsFromDistances(p2r, r2p, thresholds_m);
    const std::string& x = ref.suffix;
    report.Add(case_name, system, "fscore_5mm" + x, m.scores[0].fscore, "", variant);
    report.Add(case_name, system, "fscore_1cm" + x, m.scores[1].fscore, "", variant);
    report.Add(case_name, system, "chamfer_mm" + x, 1000 * m.chamfer_m, "mm", variant);
    report.Add(case_name, system, "accuracy_mm" + x, 1000 * m.accuracy_mean_m, "mm", variant);
    report.Add(case_name, system, "completeness_mm" + x, 1000 * m.completeness_mean_m, "mm",
               variant);
  }
}

Status WriteFusionFrameList(const FusionFrames& frames, const fs::path& path) {
  std::ofstream list(path);
  for (std::size_t i = 0; i < frames.depth.size(); ++i) {
    list << frames.depth_paths[i];
    const Eigen::Matrix4d T = frames.T_world_cam[i].ToMatrix();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) list << fmt::format(" {:.17g}", T(r, c));
    list << "\n";
  }
  if (!list.flush())
    return MakeError(ErrorCode::kIo, fmt::format("{}: cannot write", path.string()));
  return {};
}

void RunFusionCase(const SuiteContext& ctx, const std::string& case_name,
                   const FusionFrames& frames, const fs::path& frame_list, float voxel,
                   std::span<const FusionReference> references, const fs::path& scratch,
                   BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const Parallel& pool = ctx.pool;
  const std::size_t samples = options.quick ? 50000 : 200000;
  ctx.Info(fmt::format("bench fusion: {} telemesh", case_name));
  const Fused ours = FuseTelemesh(frames, voxel, pool);
  report.AddFrameTimes(case_name, "telemesh", ours.integrate_ms);
  report.Add(case_name, "telemesh", "extract_ms", ours.extract_ms, "ms");
  report.Add(case_name, "telemesh", "triangles", static_cast<double>(ours.mesh.num_triangles()),
             "");
  report.Add(case_name, "telemesh", "blocks", static_cast<double>(ours.blocks), "");
  AddFusionAccuracy(report, case_name, "telemesh", "", ours.mesh, references, samples, pool);

  if (!options.peers) return;
  struct Variant {
    const char* volume;
    const char* name;
  };
  for (const Variant v : {Variant{"legacy", "ScalableTSDFVolume"}, Variant{"vbg", "VoxelBlockGrid"},
                          Variant{"vbg-centred", "VoxelBlockGrid (cx, cy + 0.5)"}}) {
    for (bool tuned : {false, true}) {
      const std::string variant = fmt::format("{}{}", v.name, tuned ? ", tuned malloc" : "");
      ctx.Info(fmt::format("bench fusion: {} open3d {}", case_name, variant));
      const fs::path mesh_path =
          scratch / fmt::format("open3d-{}-{}-{}.ply", case_name, v.volume, tuned);
      const Open3dRun run =
          RunOpen3d(options.source_dir, frame_list, frames, voxel, kTruncationVoxels * voxel,
                    v.volume, tuned, pool.threads(), mesh_path);
      if (!run.ok) {
        ctx.Warn(fmt::format(
            "bench fusion: {}: Open3D {} did not complete (not installed: scripts/setup --peers "
            "installs it; or it failed: run bench/peers/open3d_tsdf.py by hand to see why)",
            case_name, v.name));
        break;
      }
      report.AddFrameTimes(case_name, "open3d", run.integrate_ms, variant);
      report.Add(case_name, "open3d", "extract_ms", run.extract_ms, "ms", variant);
      if (!tuned) {  // accuracy does not depend on the allocator
        auto ply = io::ReadPly(run.mesh);
        if (ply) {
          report.Add(case_name, "open3d", "triangles",
                     static_cast<double>(ply->mesh.num_triangles()), "", v.name);
          AddFusionAccuracy(report, case_name, "open3d", v.name, ply->mesh, references, samples,
                            pool);
        }
      }
      std::error_code ec;
      fs::remove(mesh_path, ec);
    }
  }
}

Status RunFusionSuite(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const fs::path dir = fs::path(options.data_dir) / kDataset;
  if (!fs::is_directory(dir)) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("{}: not found (set --data or TELEMESH_DATA)", dir.string()));
  }
  const int count = options.quick ? 50 : 500;
  const std::vector<float> voxels =
      options.quick ? std::vector<float>{0.01f} : std::vector<float>{0.01f, 0.005f};
  // The reference: a 5 mm fusion with a wide (4 cm) truncation, which averages Kinect v1's
  // centimetre noise at 2-3 m into a smooth surface. (A 2.5 mm fusion with 1 cm truncation was
  // tried: too noisy and holey to serve, F@1cm of every system against it stayed below 0.6.)
  const float reference_voxel = 0.005f;
  constexpr float kReferenceTruncationM = 0.04f;
  const Parallel& pool = ctx.pool;

  ctx.Info(fmt::format("bench fusion: loading {} frames of {}", count, kDataset));
  TELEMESH_ASSIGN_OR_RETURN(auto frames, LoadFrames(dir, count));
  report.input() = {
      {"dataset", kDataset},
      {"frames", frames.depth.size()},
      {"poses", "reference (pose.txt)"},
      {"resolution", fmt::format("{}x{}", frames.intrinsics.width, frames.intrinsics.height)}};
  report.config()["truncation_voxels"] = kTruncationVoxels;
  report.config()["max_depth_m"] = kSuiteMaxDepthM;
  report.config()["weighting"] = "constant";
  const std::string reference_text =
      fmt::format("at {} mm of the same frames (constant weights, {} cm truncation)",
                  1000 * reference_voxel, 100 * kReferenceTruncationM);
  report.config()["reference"] = fmt::format(
      "7-Scenes has no ground-truth surface: fscore_5mm, fscore_1cm, chamfer_mm, accuracy_mm and "
      "completeness_mm are against telemesh's TSDF {}, the same metrics with _vs_open3d_ref "
      "against Open3D's ScalableTSDFVolume {} (with --peers)",
      reference_text, reference_text);

  const fs::path scratch =
      fs::temp_directory_path() / fmt::format("telemesh-bench-fusion-{}", getpid());
  fs::create_directories(scratch);
  const fs::path frame_list = scratch / "frames.txt";
  TELEMESH_RETURN_IF_ERROR(WriteFusionFrameList(frames, frame_list));

  ctx.Info(fmt::format("bench fusion: reference fusion at {} mm", 1000 * reference_voxel));
  Fused reference = FuseTelemesh(frames, reference_voxel, pool, kReferenceTruncationM);
  std::vector<FusionReference> references = {{&reference.mesh, &reference.mesh, ""}};
  std::optional<TriangleMesh> open3d_reference;
  if (options.peers) {
    ctx.Info(fmt::format("bench fusion: Open3D reference fusion at {} mm", 1000 * reference_voxel));
    const fs::path mesh_path = scratch / "open3d-reference.ply";
    const Open3dRun run =
        RunOpen3d(options.source_dir, frame_list, frames, reference_voxel, kReferenceTruncationM,
                  "legacy", true, pool.threads(), mesh_path);
    if (run.ok) {
      auto ply = io::ReadPly(run.mesh);
      if (ply && !ply->mesh.triangles.empty()) open3d_reference = std::move(ply->mesh);
    }
    if (open3d_reference) {
      references.push_back({&*open3d_reference, &*open3d_reference, "_vs_open3d_ref"});
    } else {
      ctx.Warn("bench fusion: no Open3D reference fusion (scripts/setup --peers installs it)");
    }
  }

  for (float voxel : voxels) {
    const std::string case_name = fmt::format("7scenes_{}", voxel >= 0.0095f ? "1cm" : "5mm");
    RunFusionCase(ctx, case_name, frames, frame_list, voxel, references, scratch, report);
  }
  frames = FusionFrames{};  // the room's frames take their place
  reference = Fused{};
  open3d_reference.reset();
  const Status room = RunFusionRoom(ctx, scratch, report);
  std::error_code ec;
  if (!room) {
    fs::remove_all(scratch, ec);
    return room;
  }
  report.AddSpeedRatios("telemesh", "open3d");
  report.AddSpeedRatios("telemesh", "open3d", "extract_ms", "_extract");
  report.Add("all", "telemesh", "peak_rss_mb", PeakRssMb(), "MiB");
  fs::remove_all(scratch, ec);
  return {};
}

}  // namespace telemesh::harness
