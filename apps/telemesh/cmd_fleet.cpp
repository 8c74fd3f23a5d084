// telemesh fleet robot|worker|run|export: fleet mapping (docs/fleet.md). Robots publish one frame
// per Lidar revolution to Redis Streams; segmentation and reconstruction workers in consumer
// groups build the map's nodes in the map store; `run` is all of it in one process (in-process
// queues and a SQLite file, or Redis); `export` writes a region as meshes; `map --serve` serves
// the map live to viewers.
#include <chrono>
#include <csignal>
#include <filesystem>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "mesh_preview.hpp"
#include "telemesh/fleet/export.hpp"
#include "telemesh/fleet/map_server.hpp"
#include "telemesh/fleet/run.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/sim/fleet.hpp"

namespace telemesh::app {
namespace {

namespace fs = std::filesystem;
using FleetClock = std::chrono::steady_clock;

struct CommonArgs {
  std::string method = "vertical-line";
  int image_hz_tenths = 20;  // images per 10 s: 2 Hz
  int jpeg_quality = 80;
};

Expected<fleet::GroundMethod> Method(const std::string& name) {
  if (name == "vertical-line") return fleet::GroundMethod::kVerticalLine;
  if (name == "patch-planes") return fleet::GroundMethod::kPatchPlanes;
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("--method: '{}' is not vertical-line or patch-planes", name));
}

// ---------------------------------------------------------------------------------------------
// fleet robot

struct RobotArgs {
  std::string source;
  std::string redis;
  int robot = -1;
  std::string poses, calib;
  bool no_pace = false;
  std::int64_t frames = -1;
  double image_hz = 2;
  int jpeg_quality = 80;
  bool intensity = false;
};

int RunRobot(const RobotArgs& a) {
  fleet::RobotSourceOptions so;
  so.robot = a.robot;
  so.pace = a.no_pace ? 0 : -1;
  so.frames = a.frames;
  so.poses = a.poses;
  so.calib = a.calib;
  auto source = fleet::OpenRobotSource(a.source, so, Pool());
  if (!source) return Fail(source.error());
  auto broker = fleet::RedisBroker::Connect(a.redis);
  if (!broker) return Fail(broker.error());
  auto store = storage::OpenMapStore(a.redis);
  if (!store) return Fail(store.error());
  fleet::RobotClientConfig rc;
  rc.image_hz = a.image_hz;
  rc.uplink.jpeg_quality = a.jpeg_quality;
  rc.send_intensity = a.intensity;
  auto client = fleet::RobotClient::Create(**source, **broker, **store, rc);
  if (!client) return Fail(client.error());
  spdlog::info("fleet robot {}: {} -> {}", (*client)->robot(), (*source)->Describe(), a.redis);
  auto last = FleetClock::now();
  for (;;) {
    auto more = (*client)->Step();
    if (!more) return Fail(more.error());
    if (!*more) break;
    if (FleetClock::now() - last > std::chrono::seconds(5)) {
      last = FleetClock::now();
      const auto& s = (*client)->stats();
      spdlog::info("fleet robot {}: {} frames, {:.2f} MB", (*client)->robot(), s.frames,
                   static_cast<double>(s.bytes) / 1e6);
    }
  }
  const auto& s = (*client)->stats();
  const double span = std::max(1e-9, s.last_t_s - s.first_t_s);
  spdlog::info("fleet robot {}: {} frames, {} images, {:.2f} MB ({:.3f} MB/s of robot time)",
               (*client)->robot(), s.frames, s.images, static_cast<double>(s.bytes) / 1e6,
               static_cast<double>(s.bytes) / 1e6 / span);
  return kExitOk;
}

// ---------------------------------------------------------------------------------------------
// fleet worker

struct WorkerArgs {
  std::string role;
  std::string redis;
  std::string consumer;
  double seconds = 0;
  double idle_exit_s = 0;
  int claim_ms = 10000;
  std::string method = "vertical-line";
  double max_range_m = 40;
};

volatile std::sig_atomic_t g_stop_worker = 0;

int RunWorker(const WorkerArgs& a) {
  fleet::WorkerConfig wc;
  if (a.role == "segment") {
    wc.role = fleet::WorkerRole::kSegment;
  } else if (a.role == "reconstruct") {
    wc.role = fleet::WorkerRole::kReconstruct;
  } else {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("--role: '{}' is not segment or reconstruct", a.role)});
  }
  auto method = Method(a.method);
  if (!method) return Fail(method.error());
  wc.ground.method = *method;
  wc.claim_idle_ms = a.claim_ms;
  wc.max_range_m = a.max_range_m;
  wc.consumer = a.consumer.empty() ? fmt::format("{}-{}", a.role, ::getpid()) : a.consumer;
  auto broker = fleet::RedisBroker::Connect(a.redis);
  if (!broker) return Fail(broker.error());
  auto store = storage::OpenMapStore(a.redis);
  if (!store) return Fail(store.error());
  fleet::Worker worker(wc, **broker, **store);
  spdlog::info("fleet worker {} ({}) on {}", wc.consumer, a.role, a.redis);
  std::signal(SIGTERM, [](int) { g_stop_worker = 1; });
  std::signal(SIGINT, [](int) { g_stop_worker = 1; });
  const auto t0 = FleetClock::now();
  auto last_work = t0, last_log = t0;
  while (g_stop_worker == 0) {
    auto n = worker.Poll();
    if (!n) return Fail(n.error());
    const auto now = FleetClock::now();
    if (*n > 0) last_work = now;
    if (a.seconds > 0 && now - t0 >= std::chrono::duration<double>(a.seconds)) break;
    if (a.idle_exit_s > 0 && now - last_work >= std::chrono::duration<double>(a.idle_exit_s)) break;
    if (now - last_log > std::chrono::seconds(5)) {
      last_log = now;
      const auto lag = worker.Lag();
      spdlog::info("fleet worker {}: {} scans, backlog {}", wc.consumer, worker.stats().scans,
                   lag ? std::to_string(*lag) : lag.error().message);
    }
  }
  const fleet::WorkerStats& s = worker.stats();
  spdlog::info(
      "fleet worker {}: {} scans ({:.1f} ms each), {} claimed, {} dead letters, {} node updates, "
      "{} already applied, {} views",
      wc.consumer, s.scans, s.scans ? s.process_ms / static_cast<double>(s.scans) : 0.0, s.claimed,
      s.dead_letters, s.nodes_applied, s.already_applied, s.views);
  return kExitOk;
}

// ---------------------------------------------------------------------------------------------
// fleet run / export

struct RunArgs {
  std::string source = "sim://terrain";
  int robots = 3;
  double seconds = 0;
  std::int64_t frames = -1;
  std::string out;
  std::string redis;
  int segment_workers = 1, reconstruct_workers = 1;
  bool no_pace = false;
  double image_hz = 2;
  std::string method = "vertical-line";
  double max_range_m = 40;
  bool every_update = false;
  bool no_progress = false;
  bool serve = false;   // the map server on the run's store while it runs
  double linger_s = 0;  // and this long after it
  int port = 8080;
  std::string token;
  std::string web;
};

volatile std::sig_atomic_t g_stop_map = 0;

// The map server on `store`: a relay on 127.0.0.1:port with the web viewer; prints its URL.
Expected<std::unique_ptr<fleet::MapServer>> StartMapServer(const std::string& label,
                                                           const std::string& store, int port,
                                                           const std::string& token,
                                                           const std::string& web) {
  fleet::MapServerConfig mc;
  mc.store = store;
  mc.port = static_cast<std::uint16_t>(port);
  mc.token = token;
  mc.web_root = web;
  if (mc.web_root.empty() && fs::is_directory(TELEMESH_SOURCE_DIR "/web/dist"))
    mc.web_root = TELEMESH_SOURCE_DIR "/web/dist";
  TELEMESH_ASSIGN_OR_RETURN(auto server, fleet::MapServer::Start(mc));
  if (mc.web_root.empty()) {
    spdlog::info("{}: the web viewer is not built (npm ci && npm run build in web/); room {}",
                 label, server->viewer_url());
  } else {
    spdlog::info("{}: viewer: {}", label, server->viewer_url());
  }
  spdlog::info("{}: region queries: http://127.0.0.1:{}/fleet/nodes?token=...", label,
               server->port());
  return server;
}

// The robot sources of `--robots N --source S`: the simulated fleet's robots, or a fleet log's.
std::vector<std::string> RobotUris(const std::string& source, int robots) {
  std::vector<std::string> uris;
  const bool sim = source.rfind("sim://", 0) == 0;
  for (int k = 0; k < robots; ++k) {
    if (sim) {
      const std::size_t q = source.find('?');
      const std::string query = q == std::string::npos ? "" : "&" + source.substr(q + 1);
      uris.push_back(fmt::format("sim://fleet?robots={}&robot={}{}", robots, k, query));
    } else {
      uris.push_back(fmt::format("{}{}robot={}", source,
                                 source.find('?') == std::string::npos ? "?" : "&", k));
    }
  }
  return uris;
}

Status WriteExport(storage::MapStore& store, const fs::path& dir, const fleet::MapRegion& region,
                   nlohmann::json& files) {
  TELEMESH_ASSIGN_OR_RETURN(const fleet::MapExport ex, fleet::ExportRegion(store, region));
  if (ex.ground.triangles.empty())
    return MakeError(ErrorCode::kNotFound, "fleet export: the region holds no ground mesh");
  TELEMESH_RETURN_IF_ERROR(io::WriteGlb(dir / "map.glb", ex.ground));
  TELEMESH_RETURN_IF_ERROR(io::WritePly(dir / "map.ply", ex.ground));
  files["mesh"] = {"map.glb", "map.ply"};
  if (!ex.points.empty()) {
    TELEMESH_RETURN_IF_ERROR(io::WritePly(dir / "map_points.ply", ex.points));
    files["points"] = "map_points.ply";
  }
  nlohmann::json frame = {{"frame", "east-north-up, metres"},
                          {"nodes", ex.nodes},
                          {"node_bounds", {ex.min_ix, ex.min_iy, ex.max_ix, ex.max_iy}}};
  if (ex.origin_lat_lon_alt)
    frame["origin"] = {{"lat_deg", ex.origin_lat_lon_alt->x()},
                       {"lon_deg", ex.origin_lat_lon_alt->y()},
                       {"alt_m", ex.origin_lat_lon_alt->z()}};
  files["frame"] = frame;
  TELEMESH_RETURN_IF_ERROR(WriteJson(frame, (dir / "map_frame.json").string()) == kExitOk
                               ? Status{}
                               : Status(MakeError(ErrorCode::kIo, "cannot write map_frame.json")));
  const ColorImage picture = RenderMeshPreview(ex.ground, Eigen::Vector3f(0, 0, 1), 2, 600);
  TELEMESH_RETURN_IF_ERROR(io::WriteColorImage(dir / "preview.png", picture.view()));
  files["preview"] = "preview.png";
  return {};
}

nlohmann::json WorkerJson(const fleet::WorkerStats& s) {
  return {{"scans", s.scans},
          {"ends", s.ends},
          {"dead_letters", s.dead_letters},
          {"claimed", s.claimed},
          {"node_updates", s.nodes_applied},
          {"already_applied", s.already_applied},
          {"conflicts", s.conflicts},
          {"views", s.views},
          {"view_bytes", s.view_bytes},
          {"ms_per_scan", s.scans ? s.process_ms / static_cast<double>(s.scans) : 0.0},
          {"store_ms_per_scan", s.scans ? s.store_ms / static_cast<double>(s.scans) : 0.0}};
}

int RunRun(const RunArgs& a) {
  if (a.robots < 1 || a.robots > 16)
    return Fail(
        Error{ErrorCode::kInvalidArgument, fmt::format("--robots: {} is not 1-16", a.robots)});
  const fs::path out = a.out.empty() ? fs::path("fleet-run") : fs::path(a.out);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec)
    return Fail(Error{ErrorCode::kIo,
                      fmt::format("--out: cannot create {}: {}", out.string(), ec.message())});
  fleet::FleetRunConfig c;
  c.sources = RobotUris(a.source, a.robots);
  c.source_options.pace = a.no_pace ? 0 : -1;
  c.source_options.frames = a.frames;
  c.broker = a.redis;
  c.store = a.redis.empty() ? (out / "map.sqlite").string() : a.redis;
  c.segment_workers = a.segment_workers;
  c.reconstruct_workers = a.reconstruct_workers;
  c.seconds = a.seconds;
  c.robot.image_hz = a.image_hz;
  auto method = Method(a.method);
  if (!method) return Fail(method.error());
  c.worker.ground.method = *method;
  c.worker.max_range_m = a.max_range_m;
  c.worker.send_every_update = a.every_update;
  if (!a.no_progress) c.progress = [](const std::string& line) { spdlog::info("{}", line); };
  // The map's GPS origin: the simulator's.
  {
    auto store = storage::OpenMapStore(c.store);
    if (!store) return Fail(store.error());
    const sim::FleetConfig fc;
    const std::string origin = fmt::format("{:.9f} {:.9f} {:.3f}", fc.origin_lat_lon_alt.x(),
                                           fc.origin_lat_lon_alt.y(), fc.origin_lat_lon_alt.z());
    if (auto st = (*store)->PutMeta(fleet::kOriginMetaKey, origin); !st) return Fail(st.error());
  }
  std::unique_ptr<fleet::MapServer> server;
  if (a.serve) {
    auto started = StartMapServer("fleet run", c.store, a.port, a.token, a.web);
    if (!started) return Fail(started.error());
    server = std::move(*started);
  }
  spdlog::info(
      "fleet run: {} robot(s) from {}, {} segmentation and {} reconstruction worker(s), "
      "map in {}",
      a.robots, a.source, a.segment_workers, a.reconstruct_workers, c.store);
  auto stats = fleet::RunFleet(c, Pool());
  if (!stats) return Fail(stats.error());
  // Viewers get the last views before the server goes.
  if (server && !server->Flush(std::chrono::seconds(10)))
    spdlog::warn("fleet run: the map server did not send every view: {}", server->error());
  auto store = storage::OpenMapStore(c.store);
  if (!store) return Fail(store.error());
  nlohmann::json files;
  if (auto st = WriteExport(**store, out, {}, files); !st) return Fail(st.error());
  nlohmann::json robots = nlohmann::json::array();
  std::uint64_t frames = 0, bytes = 0;
  for (std::size_t i = 0; i < stats->robots.size(); ++i) {
    const auto& r = stats->robots[i];
    const double span = std::max(1e-9, r.last_t_s - r.first_t_s + 0.1);
    robots.push_back({{"frames", r.frames},
                      {"images", r.images},
                      {"bytes", r.bytes},
                      {"uplink_mb_per_s", static_cast<double>(r.bytes) / 1e6 / span}});
    frames += r.frames;
    bytes += r.bytes;
  }
  const nlohmann::json doc = {{"source", a.source},
                              {"wall_s", stats->wall_s},
                              {"robots", robots},
                              {"segment", WorkerJson(stats->segment)},
                              {"reconstruct", WorkerJson(stats->reconstruct)},
                              {"max_backlog", stats->max_lag},
                              {"final_backlog", stats->final_lag},
                              {"nodes", stats->nodes},
                              {"files", files}};
  if (WriteJson(doc, (out / "stats.json").string()) != kExitOk) return kExitError;
  if (server && a.linger_s > 0) {
    spdlog::info("fleet run: serving the map {:.0f} s more (Ctrl-C stops)", a.linger_s);
    std::signal(SIGTERM, [](int) { g_stop_map = 1; });
    std::signal(SIGINT, [](int) { g_stop_map = 1; });
    const auto end = FleetClock::now() + std::chrono::duration<double>(a.linger_s);
    while (g_stop_map == 0 && FleetClock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  spdlog::info(
      "fleet run: {} frames ({:.2f} MB uplink) in {:.1f} s, {} nodes, {} views, backlog "
      "at most {}; {}",
      frames, static_cast<double>(bytes) / 1e6, stats->wall_s, stats->nodes,
      stats->reconstruct.views, stats->max_lag, out.string());
  return kExitOk;
}

struct ExportArgs {
  std::string store;
  std::string out;
  std::vector<int> region;
};

int RunExport(const ExportArgs& a) {
  auto store = storage::OpenMapStore(a.store);
  if (!store) return Fail(store.error());
  fleet::MapRegion region;
  if (!a.region.empty()) {
    if (a.region.size() != 4)
      return Fail(Error{ErrorCode::kInvalidArgument,
                        fmt::format("--nodes: {} numbers, need 4 (min_ix min_iy max_ix max_iy)",
                                    a.region.size())});
    region = {a.region[0], a.region[1], a.region[2], a.region[3]};
  }
  std::error_code ec;
  fs::create_directories(a.out, ec);
  nlohmann::json files;
  if (auto st = WriteExport(**store, a.out, region, files); !st) return Fail(st.error());
  spdlog::info("fleet export: {} nodes to {}", files["frame"]["nodes"].get<std::size_t>(), a.out);
  return kExitOk;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// fleet map

struct MapArgs {
  bool serve = false;
  std::string store;
  int port = 8080;
  std::string token;
  std::string web;
  double seconds = 0;
};

int RunMap(const MapArgs& a) {
  if (!a.serve)
    return Fail(Error{ErrorCode::kInvalidArgument,
                      "fleet map: nothing to do without --serve (fleet export writes the map)"});
  if (a.store.rfind("redis://", 0) != 0 && !fs::is_regular_file(a.store))
    return Fail(Error{ErrorCode::kNotFound, fmt::format("--store: {}: no such map file", a.store)});
  auto server = StartMapServer("fleet map", a.store, a.port, a.token, a.web);
  if (!server) return Fail(server.error());
  std::signal(SIGTERM, [](int) { g_stop_map = 1; });
  std::signal(SIGINT, [](int) { g_stop_map = 1; });
  const auto t0 = FleetClock::now();
  auto last_log = t0;
  while (g_stop_map == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const auto now = FleetClock::now();
    if (a.seconds > 0 && now - t0 >= std::chrono::duration<double>(a.seconds)) break;
    if (const std::string e = (*server)->error();
        !e.empty() && now - last_log > std::chrono::seconds(5)) {
      spdlog::warn("fleet map: {}", e);
      last_log = now;
    }
  }
  const auto n = (*server)->counters();
  spdlog::info(
      "fleet map: {} nodes, {} node updates, {} snapshots, {} robot states, {:.2f} MB sent",
      n.nodes, n.node_updates, n.snapshots, n.robot_states, static_cast<double>(n.bytes) / 1e6);
  return kExitOk;
}

void RegisterFleet(CLI::App& app) {
  CLI::App* fleet = app.add_subcommand(
      "fleet",
      "Map terrain from a fleet of robots (Lidar, cameras, IMU-GPS) through Redis Streams "
      "workers, or all in one process");
  fleet->require_subcommand(1);

  auto r = std::make_shared<RobotArgs>();
  CLI::App* robot =
      fleet->add_subcommand("robot", "Publish one robot's frames to its ingest stream");
  robot
      ->add_option("--source", r->source,
                   "sim://terrain?robot=K, sim://fleet?robots=N&robot=K, a fleet log folder or a "
                   "KITTI folder")
      ->required();
  robot->add_option("--redis", r->redis, "redis://[user:password@]host:port[/db]")->required();
  robot->add_option("--robot", r->robot, "Which robot of a fleet source (default: the source's)");
  robot->add_option("--poses", r->poses, "KITTI folders: a KITTI or TUM pose file (default: none)");
  robot->add_option("--calib", r->calib,
                    "KITTI folders: calib.txt for the image_02 camera (default: no images)");
  robot->add_flag("--no-pace", r->no_pace, "Send as fast as the source reads, not at its rate");
  robot->add_option("--frames", r->frames, "Stop after N frames (default: the source's end)");
  robot->add_option("--image-hz", r->image_hz, "Camera images sent per second at most")
      ->default_val(r->image_hz);
  robot->add_option("--jpeg-quality", r->jpeg_quality, "JPEG quality of the images")
      ->default_val(r->jpeg_quality)
      ->check(CLI::Range(1, 100));
  robot->add_flag(
      "--intensity", r->intensity,
      "Also send the Lidar's intensity (the map does not use it; about 40 % more bytes)");
  OnRun(robot, [r] { return RunRobot(*r); });

  auto w = std::make_shared<WorkerArgs>();
  CLI::App* worker = fleet->add_subcommand(
      "worker", "Segment or reconstruct the robots' scans (a consumer group)");
  worker->add_option("--role", w->role, "segment or reconstruct")->required();
  worker->add_option("--redis", w->redis, "redis://[user:password@]host:port[/db]")->required();
  worker->add_option("--consumer", w->consumer,
                     "This worker's name in its group (default: role and process id)");
  worker->add_option("--seconds", w->seconds, "Stop after this many seconds (0: run until stopped)")
      ->default_val(w->seconds);
  worker
      ->add_option("--idle-exit", w->idle_exit_s,
                   "Stop after this many seconds without work (0: never)")
      ->default_val(w->idle_exit_s);
  worker
      ->add_option("--claim-ms", w->claim_ms,
                   "Take over entries another consumer has held this long (a dead worker's)")
      ->default_val(w->claim_ms);
  worker->add_option("--method", w->method, "Ground segmentation: vertical-line or patch-planes")
      ->default_val(w->method);
  worker
      ->add_option("--max-range", w->max_range_m,
                   "Reconstruct points within this many metres of the robot (0: all)")
      ->default_val(w->max_range_m);
  OnRun(worker, [w] { return RunWorker(*w); });

  auto a = std::make_shared<RunArgs>();
  CLI::App* run = fleet->add_subcommand(
      "run", "Robots, workers and the map in one process (a SQLite map in OUT, or Redis)");
  run->add_option("--source", a->source,
                  "sim://terrain (the simulated fleet's robots) or a fleet log folder")
      ->default_val(a->source);
  run->add_option("--robots", a->robots, "Robots (1-16)")->default_val(a->robots);
  run->add_option("--seconds", a->seconds,
                  "Stop the robots after this many seconds (0: at the source's end)")
      ->default_val(a->seconds);
  run->add_option("--frames", a->frames, "Frames per robot (default: the source's)");
  run->add_option("--out", a->out,
                  "Output folder: map.sqlite, map.glb/ply, map_points.ply, preview.png, stats.json "
                  "(default: fleet-run)");
  run->add_option("--redis", a->redis,
                  "Use this Redis for the streams and the map instead of in-process queues and "
                  "SQLite (default: none)");
  run->add_option("--segment-workers", a->segment_workers, "Segmentation worker threads")
      ->default_val(a->segment_workers);
  run->add_option("--reconstruct-workers", a->reconstruct_workers, "Reconstruction worker threads")
      ->default_val(a->reconstruct_workers);
  run->add_flag("--no-pace", a->no_pace, "Robots run as fast as their sources, not in real time");
  run->add_option("--image-hz", a->image_hz, "Camera images per robot and second at most")
      ->default_val(a->image_hz);
  run->add_option("--method", a->method, "Ground segmentation: vertical-line or patch-planes")
      ->default_val(a->method);
  run->add_option("--max-range", a->max_range_m,
                  "Reconstruct points within this many metres of the robot (0: all)")
      ->default_val(a->max_range_m);
  run->add_flag("--every-update", a->every_update,
                "Refresh a node's view on every update instead of by the sending policy");
  run->add_flag("--no-progress", a->no_progress, "No progress lines");
  run->add_flag("--serve", a->serve,
                "Serve the map live while the run goes on (as fleet map --serve; prints the "
                "viewer's URL)");
  run->add_option("--port", a->port, "--serve: port on 127.0.0.1 (0 = any free port)")
      ->default_val(a->port)
      ->check(CLI::Range(0, 65535));
  run->add_option("--token", a->token, "--serve: the room's token (default: a random one)");
  run->add_option("--web", a->web,
                  "--serve: folder of the web viewer (default: web/dist when built)");
  run->add_option("--linger", a->linger_s,
                  "--serve: keep serving the map this many seconds after the run (Ctrl-C stops)")
      ->default_val(a->linger_s)
      ->check(CLI::NonNegativeNumber);
  OnRun(run, [a] { return RunRun(*a); });

  auto e = std::make_shared<ExportArgs>();
  CLI::App* exp = fleet->add_subcommand(
      "export", "Write the map (or a region of nodes) as GLB and PLY in east-north-up metres");
  exp->add_option("--store", e->store, "The map: a SQLite file or redis://...")->required();
  exp->add_option("--out", e->out, "Output folder")->required();
  exp->add_option("--nodes", e->region, "min_ix min_iy max_ix max_iy (default: every node)")
      ->expected(4);
  OnRun(exp, [e] { return RunExport(*e); });

  auto m = std::make_shared<MapArgs>();
  CLI::App* map = fleet->add_subcommand(
      "map", "Serve the map live to viewers: pushed node updates, robots and region queries");
  map->add_flag("--serve", m->serve,
                "A relay and the web viewer on 127.0.0.1 (prints the viewer's URL)");
  map->add_option("--store", m->store, "The map: a SQLite file or redis://...")->required();
  map->add_option("--port", m->port, "Port on 127.0.0.1 (0 = any free port)")
      ->default_val(m->port)
      ->check(CLI::Range(0, 65535));
  map->add_option("--token", m->token, "The room's token (default: a random one)");
  map->add_option("--web", m->web, "Folder of the web viewer (default: web/dist when built)");
  map->add_option("--seconds", m->seconds, "Stop after this many seconds (0: until Ctrl-C)")
      ->default_val(m->seconds)
      ->check(CLI::NonNegativeNumber);
  OnRun(map, [m] { return RunMap(*m); });
}

}  // namespace telemesh::app
