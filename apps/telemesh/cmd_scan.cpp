// telemesh scan INPUT --out DIR: a scene scanned with one moving RGB-D camera. Each frame is
// tracked against the growing TSDF map and fused into it; the blocks it changed are re-meshed.
// Writes the map's mesh (GLB and PLY), the estimated trajectory (TUM), a preview picture and
// stats, and optionally the raw frames with their poses (for an offline rebuild at a finer voxel
// size with `reconstruct --static`) and the map itself (to resume the scan later).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "frame_range.hpp"
#include "mesh_preview.hpp"
#include "open_source.hpp"
#include "progress.hpp"
#include "telemesh/eval/trajectory_metrics.hpp"
#include "telemesh/fusion/map_file.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/rig_folder.hpp"
#include "telemesh/io/trajectory.hpp"
#include "telemesh/meshing/marching_cubes.hpp"
#include "telemesh/pipeline/scan.hpp"
#include "telemesh/pipeline/scan_input.hpp"
#include "telemesh/pipeline/scan_publisher.hpp"

namespace telemesh::app {
namespace {

using harness::SampleStats;
using harness::Summarize;

struct ScanArgs {
  std::string input;
  std::string out;
  std::string frames = ":";
  float voxel_m = 0.02f;
  float truncation_voxels = 4.0f;
  float max_depth_m = 4.0f;
  bool reference_poses = false;
  bool no_color = false;
  int mesh_every = 3;
  bool record = false;
  bool save_map = false;
  std::string resume;
  float swap_radius_m = 0.0f;
  bool no_progress = false;
  bool no_loop_closure = false;
  int loop_frames = 300;
  // live view: options
  bool serve = false;  // a relay and the web viewer on 127.0.0.1
  int port = 8080;
  std::string token;
  std::string relay;  // publish to this relay room instead
  std::string web;
};

// The recording a scan writes with --record: the raw frames as a rig folder, and the estimated
// poses beside them in trajectory.txt (TUM), which `reconstruct --static` prefers to any ground
// truth the folder holds.
constexpr const char* kRecordingDir = "recording";
constexpr const char* kTrajectoryFile = "trajectory.txt";

// Appends one TUM line per frame and flushes it, so an interrupted scan keeps its poses.
class TrajectoryLog {
 public:
  ~TrajectoryLog() {
    if (f_ != nullptr) std::fclose(f_);
  }
  Status Open(const std::filesystem::path& path) {
    path_ = path;
    f_ = std::fopen(path.c_str(), "w");
    if (f_ == nullptr) {
      return MakeError(ErrorCode::kIo,
                       fmt::format("{}: cannot create: {}", path.string(), std::strerror(errno)));
    }
    std::fputs("# timestamp tx ty tz qx qy qz qw (T_world_cam, estimated by telemesh scan)\n", f_);
    return {};
  }
  Status Append(std::int64_t t_ns, const Transform3d& T) {
    if (f_ == nullptr) return {};
    const std::string line = io::FormatTumTrajectory({{t_ns, T}});
    if (std::fputs(line.c_str(), f_) < 0 || std::fflush(f_) != 0) {
      return MakeError(ErrorCode::kIo, fmt::format("{}: cannot write", path_.string()));
    }
    return {};
  }

 private:
  std::filesystem::path path_;
  std::FILE* f_ = nullptr;
};

// Resident memory now, in MiB (VmRSS).
double CurrentRssMb() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return 0;
  long pages = 0, resident = 0;
  const int n = std::fscanf(f, "%ld %ld", &pages, &resident);
  std::fclose(f);
  return n == 2 ? static_cast<double>(resident) * 4096.0 / (1024.0 * 1024.0) : 0;
}

// The area the map's meshes cover seen from above (z-up worlds: the simulator's), in m²: the
// number of distinct (x, y) block columns with a mesh times a block's footprint.
double FootprintM2(const meshing::BlockMeshStore& store, float voxel_m) {
  std::set<std::pair<std::int32_t, std::int32_t>> columns;
  for (const meshing::BlockMesh* m : store.Meshes()) columns.insert({m->index.x, m->index.y});
  const double side = static_cast<double>(fusion::kBlockSide) * voxel_m;
  return static_cast<double>(columns.size()) * side * side;
}

nlohmann::json StatsJson(const std::vector<double>& v) {
  const SampleStats s = Summarize(v);
  return {{"median", s.median}, {"p90", s.p90}, {"mean", s.mean}, {"max", s.max}};
}

int RunScan(const ScanArgs& a) {
  auto range = ParseRange(a.frames);
  if (!range) return Fail(range.error());
  if (!(a.voxel_m >= 0.002f && a.voxel_m <= 0.2f)) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("--voxel: {} m is outside [0.002, 0.2]", a.voxel_m)});
  }
  if (!(a.truncation_voxels >= 1.0f)) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("--truncation: {} voxels is less than 1", a.truncation_voxels)});
  }
  if (!(a.max_depth_m > 0.2f)) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("--max-depth: {} m is not more than 0.2 m", a.max_depth_m)});
  }
  const Parallel& pool = Pool();
  auto source = OpenAnySource(a.input, pool);
  if (!source) return Fail(source.error());
  FrameSource& src = **source;
  const Rig& rig = src.rig();
  if (rig.size() != 1) {
    spdlog::warn("scan: {} has {} sensors; scanning uses the first ({})", a.input, rig.size(),
                 rig.sensors[0].name);
  }
  const SensorCalibration& sensor = rig.sensors[0];
  spdlog::info("scan: {}", src.Describe());

  std::error_code ec;
  const std::filesystem::path out_dir(a.out);
  std::filesystem::create_directories(out_dir, ec);
  if (ec) {
    return Fail(Error{ErrorCode::kIo,
                      fmt::format("{}: cannot create the output folder: {}", a.out, ec.message())});
  }

  pipeline::ScanConfig config;
  config.tsdf.voxel_m = a.voxel_m;
  config.tsdf.truncation_m = a.truncation_voxels * a.voxel_m;
  config.tsdf.max_depth_m = sensor.max_depth_m > 0
                                ? std::min(a.max_depth_m, static_cast<float>(sensor.max_depth_m))
                                : a.max_depth_m;
  if (sensor.min_depth_m > 0) config.tsdf.min_depth_m = static_cast<float>(sensor.min_depth_m);
  config.track = !a.reference_poses;
  config.color = !a.no_color;
  config.mesh_every = std::max(0, a.mesh_every);
  config.loop_closure = !a.no_loop_closure;
  config.max_stored_frames = static_cast<std::size_t>(std::max(0, a.loop_frames));
  pipeline::ScanFrameAdapter adapter(sensor);
  pipeline::ScanPipeline scan(config, adapter.intrinsics(), pool);

  if (!a.resume.empty()) {
    auto loaded = fusion::LoadMap(a.resume, config.tsdf);
    if (!loaded) return Fail(loaded.error());
    const Transform3d start = loaded->info.T_world_cam_last.value_or(Transform3d());
    spdlog::info("scan: resuming {} ({} blocks, {} frames), from its last pose", a.resume,
                 loaded->volume.num_blocks(), loaded->info.frames);
    if (std::abs(loaded->info.voxel_m - a.voxel_m) > 1e-6f) {
      return Fail(Error{ErrorCode::kInvalidArgument,
                        fmt::format("--resume: {} has {} m voxels; scan it with --voxel {}",
                                    a.resume, loaded->info.voxel_m, loaded->info.voxel_m)});
    }
    if (auto st = scan.Resume(std::move(loaded->volume), start); !st) return Fail(st.error());
  }
  const std::filesystem::path swap_path = out_dir / "swap.pack";
  if (a.swap_radius_m > 0) {
    if (auto st = scan.EnableSwap(swap_path, a.swap_radius_m); !st) return Fail(st.error());
  }
  std::optional<io::RigFolderWriter> recording;
  TrajectoryLog recorded_poses;
  if (a.record) {
    auto w = io::RigFolderWriter::Create(out_dir / kRecordingDir, rig);
    if (!w) return Fail(w.error());
    recording.emplace(std::move(*w));
    if (auto st = recorded_poses.Open(out_dir / kRecordingDir / kTrajectoryFile); !st) {
      return Fail(st.error());
    }
  }
  // live view: start
  std::unique_ptr<pipeline::ScanPublisher> publisher;
  if (a.serve || !a.relay.empty()) {
    pipeline::ScanPublisherConfig pc;
    pc.relay_url = a.relay;
    pc.port = static_cast<std::uint16_t>(a.port);
    pc.token = a.token;
    pc.camera = adapter.intrinsics();
    pc.web_root = a.web;
    if (pc.web_root.empty() && std::filesystem::is_directory(TELEMESH_SOURCE_DIR "/web/dist")) {
      pc.web_root = TELEMESH_SOURCE_DIR "/web/dist";
    }
    auto started = pipeline::ScanPublisher::Start(pc);
    if (!started) return Fail(started.error());
    publisher = std::move(*started);
    if (a.relay.empty() && pc.web_root.empty()) {
      spdlog::info("scan: the web viewer is not built (npm ci && npm run build in web/); room {}",
                   publisher->viewer_url());
    } else {
      spdlog::info("scan: viewer: {}", publisher->viewer_url());
    }
  }

  const std::int64_t total = range->Count(src.size());
  Progress progress("scan", total, !a.no_progress);
  FrameSet set;
  DepthImage depth;
  ColorImage color;
  std::vector<io::TimedPose> estimate;
  std::vector<eval::TimedPose> est_eval, ref_eval;
  std::vector<double> track_ms, raycast_ms, integrate_ms, mesh_ms, frame_ms;
  nlohmann::json memory = nlohmann::json::array();
  std::int64_t index = 0, done = 0, relocalised = 0, not_fused = 0;
  const auto wall0 = std::chrono::steady_clock::now();
  const auto sample_memory = [&](std::int64_t frame) {
    memory.push_back({{"frame", frame},
                      {"rss_mb", CurrentRssMb()},
                      {"blocks_in_memory", scan.map().num_blocks()},
                      {"blocks_on_disk", scan.swapped_blocks()},
                      {"mesh_blocks", scan.meshes().size()},
                      {"footprint_xy_m2", FootprintM2(scan.meshes(), a.voxel_m)}});
  };
  while (range->end < 0 || index < range->end) {
    auto more = src.Next(set);
    if (!more) return Fail(more.error());
    if (!*more) break;
    const std::int64_t i = index++;
    if (i < range->first) continue;
    if (set.frames.empty()) continue;
    const RGBDFrame& frame = set.frames[0];
    adapter.Prepare(frame, config.color, pool, depth, color);
    std::optional<Transform3d> reference;
    if (set.T_world_rig_gt) reference = *set.T_world_rig_gt * sensor.T_rig_depth;
    // The first frame sets the map's origin: the source's own pose when it has one, so the
    // estimate is in its frame.
    std::optional<Transform3d> pose;
    if (a.reference_poses) {
      if (!reference) {
        return Fail(
            Error{ErrorCode::kInvalidArgument,
                  fmt::format("--reference-poses: frame {} of {} has no pose", i, a.input)});
      }
      pose = reference;
    } else if (done == 0 && a.resume.empty()) {
      pose = reference.value_or(Transform3d());
    }
    const auto t0 = std::chrono::steady_clock::now();
    auto r = scan.Process(depth, color, pose);
    if (!r) return Fail(r.error());
    frame_ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    if (done > 0 && config.track) {
      track_ms.push_back(r->track_ms);
      raycast_ms.push_back(r->raycast_ms);
    }
    if (r->fused) integrate_ms.push_back(r->integrate_ms);
    if (!r->delta.empty() || r->mesh_ms > 0) mesh_ms.push_back(r->mesh_ms);
    if (r->relocalised) ++relocalised;
    if (!r->fused) {
      ++not_fused;
      spdlog::debug("scan: frame {} not fused: {}", i, r->track.message);
    }
    // live view: publish (scan, *r, frame)
    if (publisher) {
      publisher->Publish(scan, *r, frame);
      // A viewer paused integration to look around: wait here until it resumes (or leaves).
      while (publisher->paused()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    estimate.push_back({set.t_ns, r->T_world_cam});
    est_eval.push_back({static_cast<double>(set.t_ns) * 1e-9, r->T_world_cam});
    if (reference) ref_eval.push_back({static_cast<double>(set.t_ns) * 1e-9, *reference});
    if (recording) {
      if (auto st = recording->Write(set); !st) return Fail(st.error());
      if (auto st = recorded_poses.Append(set.t_ns, r->T_world_cam); !st) return Fail(st.error());
    }
    if (done % 30 == 0) sample_memory(i);
    ++done;
    progress.Update(done);
  }
  progress.Finish();
  if (done == 0) {
    return Fail(Error{ErrorCode::kNotFound,
                      fmt::format("{}: no frames in the range {}", a.input, a.frames)});
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const auto m0 = std::chrono::steady_clock::now();
  scan.FlushMesh();
  if (publisher && !publisher->Flush(scan, std::chrono::seconds(5))) {
    spdlog::warn("scan: live view: {}", publisher->connection_error());
  }
  // Everything in memory meshes in one pass (vertices shared across block seams); a map partly on
  // disk is the mesh store's blocks, which hold the swapped-out blocks' meshes too.
  const TriangleMesh mesh = scan.swapped_blocks() == 0 ? meshing::ExtractMesh(scan.map(), pool)
                                                       : scan.meshes().Assemble();
  const double final_mesh_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - m0).count();
  sample_memory(index - 1);
  if (recording) {
    if (auto st = recording->Close(); !st) return Fail(st.error());
  }
  if (auto st = io::WriteGlb(out_dir / "mesh.glb", mesh); !st) return Fail(st.error());
  if (auto st = io::WritePly(out_dir / "mesh.ply", mesh); !st) return Fail(st.error());
  if (auto st = io::WriteTumTrajectory(out_dir / kTrajectoryFile, estimate); !st) {
    return Fail(st.error());
  }
  if (a.save_map) {
    fusion::MapInfo info;
    info.frames = static_cast<std::uint64_t>(done);
    info.T_world_cam_last = estimate.back().T_world_cam;
    if (auto st = fusion::SaveMap(out_dir / "map.tmap", scan.map(), scan.swap(), info); !st) {
      return Fail(st.error());
    }
  }
  if (!mesh.empty()) {
    // Seen around the first camera's up direction (its -y axis).
    const Eigen::Vector3f up = (-estimate.front().T_world_cam.R.col(1)).cast<float>();
    const ColorImage picture = RenderMeshPreview(mesh, up);
    if (auto st = io::WriteColorImage(out_dir / "preview.png", picture.view()); !st) {
      return Fail(st.error());
    }
  }

  nlohmann::json stats = {{"input", a.input},
                          {"frames", done},
                          {"voxel_m", a.voxel_m},
                          {"truncation_m", config.tsdf.truncation_m},
                          {"max_depth_m", config.tsdf.max_depth_m},
                          {"tracking", config.track ? "frame-to-model" : "reference poses"},
                          {"color", config.color},
                          {"resumed_from", a.resume},
                          {"fused_frames", done - not_fused},
                          {"lost_frames", scan.lost_frames()},
                          {"loop_closures", scan.loop_closures()},
                          {"relocalised_frames", relocalised},
                          {"blocks", scan.map().num_blocks() + scan.swapped_blocks()},
                          {"blocks_on_disk", scan.swapped_blocks()},
                          {"vertices", mesh.num_vertices()},
                          {"triangles", mesh.num_triangles()},
                          {"wall_s", wall_s},
                          {"fps", static_cast<double>(done) / std::max(wall_s, 1e-9)},
                          {"peak_rss_mb", harness::PeakRssMb()},
                          {"final_mesh_ms", final_mesh_ms},
                          {"times_ms",
                           {{"frame", StatsJson(frame_ms)},
                            {"raycast", StatsJson(raycast_ms)},
                            {"track", StatsJson(track_ms)},
                            {"integrate", StatsJson(integrate_ms)},
                            {"mesh_update", StatsJson(mesh_ms)}}},
                          {"memory", memory},
                          {"files",
                           {{"mesh", {"mesh.glb", "mesh.ply"}},
                            {"trajectory", kTrajectoryFile},
                            {"preview", "preview.png"},
                            {"recording", a.record ? kRecordingDir : ""},
                            {"map", a.save_map ? "map.tmap" : ""}}}};
  std::string accuracy;
  if (config.track && ref_eval.size() >= 3) {
    auto m = eval::CompareTrajectories(est_eval, ref_eval);
    if (m) {
      stats["trajectory_vs_reference"] = {{"matched", m->matched},
                                          {"ate_rmse_m", m->ate_rmse_m},
                                          {"ate_max_m", m->ate_max_m},
                                          {"rpe_trans_rmse_m", m->rpe_trans_rmse_m},
                                          {"rpe_rot_rmse_deg", m->rpe_rot_rmse_deg}};
      accuracy = fmt::format(", ATE {:.1f} mm against the source's poses", m->ate_rmse_m * 1e3);
    }
  }
  if (auto rc = WriteJson(stats, (out_dir / "stats.json").string()); rc != 0) return rc;
  if (scan.swapped_blocks() > 0 || a.swap_radius_m > 0) {
    std::filesystem::remove(swap_path, ec);  // scratch space
  }
  spdlog::info(
      "scan: {} frames in {:.1f} s ({:.1f} fps; median {:.1f} ms per frame), {} lost{}; mesh {} "
      "triangles in {}",
      done, wall_s, static_cast<double>(done) / std::max(wall_s, 1e-9), Summarize(frame_ms).median,
      scan.lost_frames(), accuracy, mesh.num_triangles(), a.out);
  return kExitOk;
}

}  // namespace

void RegisterScan(CLI::App& app) {
  auto a = std::make_shared<ScanArgs>();
  CLI::App* sub = app.add_subcommand(
      "scan", "Scan a scene with one moving RGB-D camera into a TSDF map and its mesh");
  sub->add_option("input", a->input, "A dataset folder, rig folder, recording or sim:// URL")
      ->required();
  sub->add_option("--out", a->out,
                  "Output folder (mesh.glb, mesh.ply, trajectory.txt, preview.png, stats.json)")
      ->required();
  sub->add_option("--frames", a->frames, "Frames A:B (half open; A: or :B or N for one frame)")
      ->default_val(a->frames);
  sub->add_option("--voxel", a->voxel_m, "Voxel size in metres")->default_val(a->voxel_m);
  sub->add_option("--truncation", a->truncation_voxels, "Truncation band in voxels")
      ->default_val(a->truncation_voxels);
  sub->add_option("--max-depth", a->max_depth_m,
                  "Ignore depth beyond this many metres (and beyond the sensor's range)")
      ->default_val(a->max_depth_m);
  sub->add_flag("--reference-poses", a->reference_poses,
                "Fuse every frame at the source's own pose instead of tracking the camera");
  sub->add_flag("--no-color", a->no_color, "Fuse and track depth only");
  sub->add_option("--mesh-every", a->mesh_every,
                  "Re-mesh the changed blocks every N frames (0: only at the end)")
      ->default_val(a->mesh_every);
  sub->add_flag("--record", a->record,
                "Also write the raw frames and estimated poses to OUT/recording (rebuild later "
                "with reconstruct --static)");
  sub->add_flag("--save-map", a->save_map, "Also write the map to OUT/map.tmap (resume later)");
  sub->add_option("--resume", a->resume,
                  "Continue the scan saved in this map file, from where it ended (default: a new "
                  "map)");
  sub->add_option("--swap-radius", a->swap_radius_m,
                  "Keep only blocks within this many metres of the camera in memory; the rest go "
                  "to a compressed file in OUT and come back when revisited (0: keep all)")
      ->default_val(a->swap_radius_m);
  sub->add_flag("--no-loop-closure", a->no_loop_closure,
                "No loop closure (no pose graph, no re-integration of moved frames)");
  sub->add_option("--loop-frames", a->loop_frames,
                  "Keep the last N fused frames (about 0.85 MB each at 640x480) to re-integrate "
                  "when a loop closes")
      ->default_val(a->loop_frames);
  sub->add_flag("--no-progress", a->no_progress, "No progress bar");
  // live view: options
  sub->add_flag("--serve", a->serve,
                "Show the scan live: a relay and the web viewer on 127.0.0.1 (prints the viewer's "
                "URL); the map grows by block deltas, a viewer can pause integration");
  sub->add_option("--port", a->port, "--serve: port on 127.0.0.1 (0 = any free port)")
      ->default_val(a->port)
      ->check(CLI::Range(0, 65535));
  sub->add_option("--token", a->token, "--serve: the room's token (default: a random one)");
  sub->add_option("--relay", a->relay,
                  "Publish the live view to this relay room instead "
                  "(ws://HOST:PORT/room/NAME?token=T, tcp://...; default: none, --serve runs "
                  "its own)");
  sub->add_option("--web", a->web,
                  "--serve: folder of the web viewer (default: web/dist when built)");
  OnRun(sub, [a] { return RunScan(*a); });
}

}  // namespace telemesh::app
