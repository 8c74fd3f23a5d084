// bench fleet: ground segmentation of the robots' HDL-32E scans. Both methods of fleet/ground.hpp
// on simulated revolutions of the fleet (range noise and dropouts on), one thread, scored against
// the simulator's labels (1 = ground); on the ISPRS airborne samples (unordered) for the patch
// method. With --peers, PCL's ProgressiveMorphologicalFilter (bench/peers/pcl_ground.cpp) on the
// same clouds in the same run. Then the pipeline on a pre-recorded fleet log (sim::FleetWriter, in
// the suite's scratch folder): reconstruction per scan, the uplink per robot, the sending policy's
// traffic, worker processes on a redis-server of its own, and three robots sustained in one
// process.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zstd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/fleet/georef.hpp"
#include "telemesh/fleet/ground.hpp"
#include "telemesh/fleet/run.hpp"
#include "telemesh/fleet/workers.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/sim/fleet.hpp"
#include "telemesh/storage/map_store.hpp"

namespace telemesh::harness {
namespace {

namespace fs = std::filesystem;
using Eigen::Vector3f;

struct Cloud {
  std::string name;
  std::vector<Vector3f> points;  // z up, local origin
  std::vector<std::uint8_t> truth;
  std::vector<float> azimuth_deg;  // Lidar scans only
};

// Pooled counts over clouds.
struct Pooled {
  std::size_t tp = 0, fp = 0, fn = 0;
  void Add(const fleet::GroundScore& s) {
    tp += s.true_pos;
    fp += s.false_pos;
    fn += s.false_neg;
  }
  double Precision() const {
    return tp + fp ? static_cast<double>(tp) / static_cast<double>(tp + fp) : 0.0;
  }
  double Recall() const {
    return tp + fn ? static_cast<double>(tp) / static_cast<double>(tp + fn) : 0.0;
  }
  double F1() const {
    const double p = Precision(), r = Recall();
    return p + r > 0 ? 2 * p * r / (p + r) : 0.0;
  }
};

void AddScores(BenchReport& report, const std::string& case_name, const std::string& system,
               const std::string& variant, const std::vector<double>& ms, const Pooled& s) {
  const SampleStats t = Summarize(ms);
  report.Add(case_name, system, "segment_ms", t.median, "ms", variant);
  report.Add(case_name, system, "segment_ms_p90", t.p90, "ms", variant);
  report.Add(case_name, system, "ground_precision", s.Precision(), "", variant);
  report.Add(case_name, system, "ground_recall", s.Recall(), "", variant);
  report.Add(case_name, system, "ground_f1", s.F1(), "", variant);
}

// Simulated revolutions in the segmenter's frame (fleet/ground.hpp): world points by their
// firing-time pose, minus base_link's position at the revolution's start.
Status SimulatedScans(const SuiteContext& ctx, int count, std::vector<Cloud>& out) {
  sim::FleetConfig cfg;
  cfg.robots = 3;
  auto fleet = sim::Fleet::Create(cfg, ctx.pool);
  if (!fleet) return Unexpected(fleet.error());
  sim::Fleet& f = **fleet;
  const double dt = 1.0 / f.lidar().rate_hz;
  io::LidarScan scan;
  for (int k = 0; k < count; ++k) {
    const int robot = k % cfg.robots;
    const std::int64_t index = 5 + 11 * k;
    f.Scan(robot, index, ctx.pool, scan);
    const double t0 = static_cast<double>(index) * dt;
    const Transform3d T0 = f.PoseAt(robot, t0);
    Cloud c;
    c.name = fmt::format("robot{}-rev{}", robot, index);
    fleet::ScanToWorld(scan, f.T_base_lidar(), T0, f.PoseAt(robot, t0 + dt), dt, c.points);
    for (Vector3f& p : c.points) p -= T0.t.cast<float>();
    c.truth = scan.cloud.labels;
    c.azimuth_deg = scan.azimuth_deg;
    out.push_back(std::move(c));
    ctx.Progress("bench fleet: simulating scans", k + 1, count);
  }
  return {};
}

// ISPRS samples: ground = the points that also appear in sampNN-utm-ground.pcd (exact xyz).
Status IsprsSamples(const fs::path& dir, bool quick, std::vector<Cloud>& out) {
  std::vector<std::string> names = {"11", "12", "21", "22", "23", "24", "31", "41",
                                    "42", "51", "52", "53", "54", "61", "71"};
  if (quick) names = {"11", "31", "53"};
  for (const std::string& n : names) {
    auto all = io::ReadPcd(dir / fmt::format("samp{}-utm.pcd", n));
    if (!all) return Unexpected(all.error());
    auto ground = io::ReadPcd(dir / fmt::format("samp{}-utm-ground.pcd", n));
    if (!ground) return Unexpected(ground.error());
    using Key = std::array<std::uint32_t, 3>;
    auto key = [](const Vector3f& p) {
      Key k;
      std::memcpy(k.data(), p.data(), sizeof(k));
      return k;
    };
    std::vector<Key> g;
    g.reserve(ground->cloud.size());
    for (const Vector3f& p : ground->cloud.positions) g.push_back(key(p));
    std::sort(g.begin(), g.end());
    Cloud c;
    c.name = "samp" + n;
    const std::vector<Vector3f>& pts = all->cloud.positions;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300);
    for (const Vector3f& p : pts) lo = lo.cwiseMin(p.cast<double>());
    for (const Vector3f& p : pts) {
      c.points.push_back((p.cast<double>() - lo).cast<float>());
      c.truth.push_back(std::binary_search(g.begin(), g.end(), key(p)) ? 1 : 0);
    }
    out.push_back(std::move(c));
  }
  return {};
}

// Segments every cloud with one thread: median time and pooled scores.
void RunOurs(const std::vector<Cloud>& clouds, const fleet::GroundConfig& config, bool azimuth,
             std::vector<double>& ms, Pooled& pooled) {
  fleet::GroundSegmenter seg(config);
  std::vector<std::uint8_t> labels;
  // Warm-up over every cloud: the timed pass runs with the buffers at their final sizes.
  for (const Cloud& c : clouds) seg.Segment(c.points, labels, c.azimuth_deg);
  for (const Cloud& c : clouds) {
    const auto t0 = std::chrono::steady_clock::now();
    seg.Segment(c.points, labels,
                azimuth ? std::span<const float>(c.azimuth_deg) : std::span<const float>());
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    pooled.Add(fleet::ScoreGround(labels, c.truth));
  }
}

// PCL's ProgressiveMorphologicalFilter on the same clouds (written as PCD); false when it failed.
bool RunPcl(const SuiteContext& ctx, const fs::path& peer, const std::vector<Cloud>& clouds,
            const std::string& tag, const std::string& params, std::vector<double>& ms,
            Pooled& pooled) {
  const fs::path dir =
      fs::temp_directory_path() / fmt::format("telemesh-bench-fleet-{}-{}", getpid(), tag);
  std::error_code ec;
  fs::create_directories(dir, ec);
  const fs::path list = dir / "list.txt";
  {
    std::ofstream l(list);
    for (std::size_t k = 0; k < clouds.size(); ++k) {
      PointCloud pc;
      pc.positions = clouds[k].points;
      const fs::path p = dir / fmt::format("{}.pcd", k);
      if (Status st = io::WritePcd(p, io::ToPcd(pc)); !st) {
        ctx.Warn(fmt::format("bench fleet: PCL peer skipped: {}", st.error().message));
        return false;
      }
      l << p.string() << "\n";
    }
  }
  const std::string cmd = fmt::format("{} --list {} --out {} {} 2>{}", peer.string(), list.string(),
                                      dir.string(), params, (dir / "pcl.log").string());
  const auto text = RunCapture(cmd);
  bool ok = false;
  if (!text) {
    ctx.Warn(fmt::format("bench fleet: PCL peer failed (see {})", (dir / "pcl.log").string()));
  } else {
    const nlohmann::json j = nlohmann::json::parse(*text, nullptr, false);
    if (j.is_object() && j.contains("segment_ms") && j["segment_ms"].size() == clouds.size()) {
      ok = true;
      for (std::size_t k = 0; k < clouds.size() && ok; ++k) {
        ms.push_back(j["segment_ms"][k].get<double>());
        std::ifstream f(dir / fmt::format("{}.labels", k), std::ios::binary);
        std::vector<std::uint8_t> labels(clouds[k].points.size());
        f.read(reinterpret_cast<char*>(labels.data()), static_cast<std::streamsize>(labels.size()));
        ok = static_cast<bool>(f);
        if (ok) pooled.Add(fleet::ScoreGround(labels, clouds[k].truth));
      }
    }
    if (!ok) ctx.Warn("bench fleet: PCL peer printed no usable result");
  }
  fs::remove_all(dir, ec);
  return ok;
}

// The patch method with the airborne settings (fleet::AirbornePatchConfig).
fleet::GroundConfig AirborneConfig() {
  fleet::GroundConfig cfg;
  cfg.method = fleet::GroundMethod::kPatchPlanes;
  cfg.max_range_m = 0;
  cfg.patch = fleet::AirbornePatchConfig();
  return cfg;
}

// ---------------------------------------------------------------------------------------------
// The pipeline on a pre-recorded fleet log (its own namespace: the harness builds in unity
// batches).
namespace pipeline_cases {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct LogSpec {
  int robots = 3;
  double seconds = 20;
  double camera_hz = 2;
};

// The suite's scratch folder: kept between runs, so that a fleet log is written once.
fs::path Scratch() { return fs::temp_directory_path() / "telemesh-bench-fleet"; }

// Writes the fleet log (or reuses one that was finished before: it has a "complete" marker).
Expected<fs::path> FleetLog(const SuiteContext& ctx, const LogSpec& spec) {
  const fs::path dir =
      Scratch() / fmt::format("log-r{}-s{:.0f}-c{:.0f}", spec.robots, spec.seconds, spec.camera_hz);
  const fs::path marker = dir / "complete";
  if (fs::exists(marker)) {
    ctx.Info(fmt::format("bench fleet: reusing the fleet log {}", dir.string()));
    return dir;
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir, ec);
  if (ec)
    return MakeError(ErrorCode::kIo,
                     fmt::format("bench fleet: cannot create {}: {}", dir.string(), ec.message()));
  sim::FleetConfig cfg;
  cfg.robots = spec.robots;
  cfg.seconds = spec.seconds;
  cfg.camera_hz = spec.camera_hz;
  TELEMESH_ASSIGN_OR_RETURN(auto fleet, sim::Fleet::Create(cfg, ctx.pool));
  TELEMESH_ASSIGN_OR_RETURN(sim::FleetWriter writer, sim::FleetWriter::Create(dir, *fleet));
  const std::string label = fmt::format("bench fleet: writing the fleet log ({} robots, {:.0f} s)",
                                        spec.robots, spec.seconds);
  for (std::int64_t k = 0; k < writer.steps(); ++k) {
    TELEMESH_RETURN_IF_ERROR(writer.WriteStep(k, ctx.pool));
    ctx.Progress(label, k + 1, writer.steps());
  }
  TELEMESH_RETURN_IF_ERROR(writer.Close());
  std::ofstream(marker) << "ok\n";
  return dir;
}

std::string LogUri(const fs::path& log, int robot) {
  return fmt::format("{}?robot={}", log.string(), robot);
}

// One robot's uplink messages as its RobotClient published them (the end of stream last), and its
// registration in the map store, to replay into any broker and store.
struct RecordedRobot {
  std::uint32_t robot = 0;
  std::vector<std::vector<std::uint8_t>> messages;
  std::vector<std::uint8_t> state;  // the store's robot record
  std::string next_seq;
  fleet::RobotClientStats stats;
  double rate_hz = 10;
};

Expected<RecordedRobot> RecordRobot(const SuiteContext& ctx, const fs::path& log, int robot,
                                    const fleet::RobotClientConfig& client_config) {
  fleet::RobotSourceOptions so;
  so.pace = 0;
  TELEMESH_ASSIGN_OR_RETURN(auto source, fleet::OpenRobotSource(LogUri(log, robot), so, ctx.pool));
  fleet::MemoryBroker broker;
  const fs::path db = Scratch() / fmt::format("record-{}-{}.sqlite", getpid(), robot);
  std::error_code ec;
  fs::remove(db, ec);
  RecordedRobot rec;
  {
    TELEMESH_ASSIGN_OR_RETURN(auto store, storage::OpenMapStore(db.string()));
    fleet::RobotClientConfig cc = client_config;
    cc.maxlen = 0;  // keep every message
    TELEMESH_ASSIGN_OR_RETURN(auto client, fleet::RobotClient::Create(*source, broker, *store, cc));
    while (true) {
      TELEMESH_ASSIGN_OR_RETURN(const bool more, client->Step());
      if (!more) break;
    }
    rec.robot = client->robot();
    rec.stats = client->stats();
    rec.rate_hz = source->rate_hz();
    TELEMESH_ASSIGN_OR_RETURN(const auto robots, store->Robots());
    for (const storage::RobotRecord& r : robots)
      if (r.robot == rec.robot) rec.state = r.state;
    TELEMESH_ASSIGN_OR_RETURN(const auto next,
                              store->GetMeta(fmt::format("robot:{}:next_seq", rec.robot)));
    rec.next_seq = next.value_or("0");
  }
  fs::remove(db, ec);
  const std::string stream = fleet::IngestStream(rec.robot);
  TELEMESH_RETURN_IF_ERROR(broker.EnsureGroup(stream, "bench"));
  const std::vector<std::string> streams = {stream};
  TELEMESH_ASSIGN_OR_RETURN(auto entries, broker.Read("bench", "bench", streams, 1000000, 0));
  for (fleet::StreamEntry& e : entries) rec.messages.push_back(std::move(e.payload));
  return rec;
}

// Publishes the recorded messages and registers the robot, as its client would have.
Status Replay(const RecordedRobot& rec, fleet::Broker& broker, storage::MapStore& store) {
  TELEMESH_RETURN_IF_ERROR(store.PutRobot(rec.robot, rec.state));
  TELEMESH_RETURN_IF_ERROR(
      store.PutMeta(fmt::format("robot:{}:next_seq", rec.robot), rec.next_seq));
  for (const auto& m : rec.messages) {
    TELEMESH_ASSIGN_OR_RETURN(const std::string id,
                              broker.Publish(fleet::IngestStream(rec.robot), m, 0));
    (void)id;
  }
  return {};
}

// Polls a worker until it found nothing `quiet` times in a row.
Status Drain(fleet::Worker& worker, int quiet = 2) {
  int idle = 0;
  while (idle < quiet) {
    TELEMESH_ASSIGN_OR_RETURN(const std::size_t n, worker.Poll());
    idle = n == 0 ? idle + 1 : 0;
  }
  return {};
}

struct LocalRun {
  std::vector<double> reconstruct_ms, store_ms;
  fleet::WorkerStats reconstruct;
};

// One robot's recorded scans through an in-process broker and a SQLite store: a segmentation
// worker first, then one reconstruction worker, one scan per Poll (its per-scan times).
Expected<LocalRun> RunLocal(const RecordedRobot& rec, bool every_update, const std::string& tag) {
  fleet::MemoryBroker broker;
  const fs::path db = Scratch() / fmt::format("local-{}-{}.sqlite", getpid(), tag);
  std::error_code ec;
  fs::remove(db, ec);
  LocalRun run;
  {
    TELEMESH_ASSIGN_OR_RETURN(auto store, storage::OpenMapStore(db.string()));
    TELEMESH_RETURN_IF_ERROR(Replay(rec, broker, *store));
    fleet::WorkerConfig wc;
    wc.block_ms = 50;
    wc.segmented_maxlen = 0;
    wc.role = fleet::WorkerRole::kSegment;
    wc.consumer = "segment-0";
    fleet::Worker segment(wc, broker, *store);
    TELEMESH_RETURN_IF_ERROR(Drain(segment));
    wc.role = fleet::WorkerRole::kReconstruct;
    wc.consumer = "reconstruct-0";
    wc.send_every_update = every_update;
    fleet::Worker reconstruct(wc, broker, *store);
    int idle = 0;
    while (idle < 2) {
      const fleet::WorkerStats before = reconstruct.stats();
      TELEMESH_ASSIGN_OR_RETURN(const std::size_t n, reconstruct.Poll());
      idle = n == 0 ? idle + 1 : 0;
      const fleet::WorkerStats& after = reconstruct.stats();
      if (after.scans == before.scans + 1) {
        run.reconstruct_ms.push_back(after.process_ms - before.process_ms);
        run.store_ms.push_back(after.store_ms - before.store_ms);
      }
    }
    run.reconstruct = reconstruct.stats();
  }
  fs::remove(db, ec);
  fs::remove(db.string() + "-wal", ec);
  fs::remove(db.string() + "-shm", ec);
  return run;
}

// TerrainBuilder::AddScan alone on robot 0's decoded uplinks (segmented, the reconstruction range
// applied as the worker does), and the uplink's parts per frame.
struct ScanParts {
  std::vector<double> add_scan_ms;
  // Per scan, over the nodes it changed: their states saved and their views written (what a
  // worker's store step does besides the store's own Apply), and how many nodes that is.
  std::vector<double> save_state_ms, write_view_ms, dirty_nodes;
  std::uint64_t frames = 0, lidar_bytes = 0, image_bytes = 0, float_zstd_bytes = 0, images = 0;
};

Expected<ScanParts> MeasureScans(const RecordedRobot& rec, const fleet::WorkerConfig& wc) {
  ScanParts parts;
  fleet::GroundSegmenter segmenter(wc.ground);
  fleet::TerrainBuilder builder(wc.terrain);
  std::vector<Vector3f> world, relative;
  std::vector<std::uint8_t> labels, out, packed;
  std::vector<fleet::NodeKey> dirty;
  for (const auto& m : rec.messages) {
    if (m.size() >= 4 && std::memcmp(m.data(), "TMEN", 4) == 0) continue;
    auto frame = fleet::DecodeUplink(m);
    if (!frame) continue;  // the end of stream
    // The uplink's parts: the same frame without its images is the Lidar's share.
    fleet::RobotFrame lidar_only = *frame;
    lidar_only.images.clear();
    TELEMESH_ASSIGN_OR_RETURN(const auto lidar, fleet::EncodeUplink(lidar_only));
    ++parts.frames;
    parts.lidar_bytes += lidar.size();
    parts.image_bytes += m.size() - std::min(m.size(), lidar.size());
    parts.images += frame->images.size();
    // The baseline: float xyz with zstd alone (level 3).
    const auto& pos = frame->scan.cloud.positions;
    const std::size_t raw = pos.size() * sizeof(Vector3f);
    packed.resize(ZSTD_compressBound(raw));
    const std::size_t z = ZSTD_compress(packed.data(), packed.size(), pos.data(), raw, 3);
    if (!ZSTD_isError(z)) parts.float_zstd_bytes += z;

    fleet::FrameToWorld(*frame, wc.revolution_s, world);
    relative.resize(world.size());
    const Vector3f origin = frame->T_world_base.t.cast<float>();
    for (std::size_t i = 0; i < world.size(); ++i) relative[i] = world[i] - origin;
    segmenter.Segment(relative, labels, frame->scan.azimuth_deg);
    if (wc.max_range_m > 0) {
      const Eigen::Vector2f c = origin.head<2>();
      const auto r2 = static_cast<float>(wc.max_range_m * wc.max_range_m);
      std::size_t n = 0;
      for (std::size_t i = 0; i < world.size(); ++i) {
        if ((world[i].head<2>() - c).squaredNorm() > r2) continue;
        world[n] = world[i];
        labels[n++] = labels[i];
      }
      world.resize(n);
      labels.resize(n);
    }
    std::vector<fleet::TerrainCamera> cameras;
    for (const fleet::RobotImage& im : frame->images)
      cameras.push_back({&im.model, frame->T_world_base * im.T_base_cam, im.image.view()});
    const fleet::TerrainScan scan{world, labels, cameras};
    const auto t0 = Clock::now();
    TELEMESH_RETURN_IF_ERROR(builder.AddScan(scan, dirty));
    parts.add_scan_ms.push_back(MsSince(t0));
    const auto t1 = Clock::now();
    for (const fleet::NodeKey& k : dirty) TELEMESH_RETURN_IF_ERROR(builder.SaveState(k, out));
    parts.save_state_ms.push_back(MsSince(t1));
    const auto t2 = Clock::now();
    for (const fleet::NodeKey& k : dirty) TELEMESH_RETURN_IF_ERROR(builder.WriteView(k, 1, out));
    parts.write_view_ms.push_back(MsSince(t2));
    parts.dirty_nodes.push_back(static_cast<double>(dirty.size()));
  }
  return parts;
}

// ---------------------------------------------------------------------------------------------
// Child processes: a redis-server of the suite's own and worker processes of this program.

int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0)
    port = ntohs(addr.sin_port);
  close(fd);
  return port;
}

// True when something answers an inline PING on 127.0.0.1:port with +PONG.
bool Pong(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return false;
  timeval tv{1, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  bool ok = false;
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      send(fd, "PING\r\n", 6, MSG_NOSIGNAL) == 6) {
    char buf[64];
    const ssize_t n = recv(fd, buf, sizeof(buf), 0);
    ok = n >= 5 && std::memcmp(buf, "+PONG", 5) == 0;
  }
  close(fd);
  return ok;
}

// A child process that dies with this one; stopped (SIGTERM, then SIGKILL) when destroyed.
class Child {
 public:
  static Expected<std::unique_ptr<Child>> Spawn(const std::vector<std::string>& args,
                                                const fs::path& log) {
    std::vector<std::string> a = args;
    std::vector<char*> argv;
    for (std::string& s : a) argv.push_back(s.data());
    argv.push_back(nullptr);
    const pid_t parent = getpid();
    const pid_t pid = fork();
    if (pid < 0)
      return MakeError(ErrorCode::kInternal, fmt::format("fork: {}", std::strerror(errno)));
    if (pid == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (getppid() != parent) _exit(127);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd >= 0) {
        dup2(fd, STDOUT_FILENO);
        dup2(fd, STDERR_FILENO);
        close(fd);
      }
      execv(argv[0], argv.data());
      _exit(127);
    }
    auto c = std::unique_ptr<Child>(new Child);
    c->pid_ = pid;
    return c;
  }
  ~Child() { Stop(); }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  bool Exited() {
    if (pid_ <= 0) return true;
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return true;
    }
    return false;
  }
  void Stop() {
    if (pid_ <= 0) return;
    kill(pid_, SIGTERM);
    if (!WaitExit(5.0)) {
      kill(pid_, SIGKILL);
      WaitExit(5.0);
    }
    pid_ = -1;
  }

 private:
  Child() = default;
  bool WaitExit(double seconds) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(seconds);
    while (Clock::now() < deadline) {
      int status = 0;
      const pid_t r = waitpid(pid_, &status, WNOHANG);
      if (r == pid_ || r < 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  pid_t pid_ = -1;
};

constexpr const char* kRedisServer = "/usr/bin/redis-server";

// redis-server on 127.0.0.1 at a free port, nothing saved, in `dir`; answers PING within 10 s.
Expected<std::unique_ptr<Child>> StartRedis(const fs::path& dir, int& port) {
  port = FreePort();
  if (port == 0) return MakeError(ErrorCode::kIo, "no free port on 127.0.0.1");
  std::error_code ec;
  fs::create_directories(dir, ec);
  TELEMESH_ASSIGN_OR_RETURN(
      auto child,
      Child::Spawn({kRedisServer, "--port", std::to_string(port), "--bind", "127.0.0.1", "--dir",
                    dir.string(), "--save", "", "--appendonly", "no", "--daemonize", "no"},
                   dir / "redis.log"));
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  while (Clock::now() < deadline) {
    if (child->Exited())
      return MakeError(ErrorCode::kInternal, fmt::format("redis-server exited at start (see {})",
                                                         (dir / "redis.log").string()));
    if (Pong(port)) return child;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return MakeError(ErrorCode::kInternal, "redis-server did not answer PING within 10 s");
}

// Entries of both groups not yet done over these robots' streams.
Expected<std::uint64_t> Backlog(fleet::Broker& broker, const std::vector<std::uint32_t>& robots) {
  std::uint64_t lag = 0;
  for (const std::uint32_t r : robots) {
    TELEMESH_ASSIGN_OR_RETURN(const fleet::StreamLag a,
                              broker.Lag(fleet::IngestStream(r), fleet::kSegmentGroup));
    TELEMESH_ASSIGN_OR_RETURN(const fleet::StreamLag b,
                              broker.Lag(fleet::SegmentedStream(r), fleet::kReconstructGroup));
    lag += a.total() + b.total();
  }
  return lag;
}

struct RedisRun {
  double scans_per_s = 0, wall_s = 0;
  std::uint64_t scans = 0;
  std::vector<double> latency_ms;
  bool drained = false;
};

// `workers` processes of each role on a fresh redis-server: the recorded scans published first,
// then the workers started; scans per second from their start to the backlog's end. Then
// latency: robot 0 sends `latency_scans` more scans at most 10 Hz, each timed from its publish to
// both groups done with it (a scan is acknowledged after its node updates are stored).
Expected<RedisRun> RunRedis(const SuiteContext& ctx, const std::vector<RecordedRobot>& recs,
                            const fs::path& log, int workers, int latency_scans) {
  const fs::path dir = Scratch() / fmt::format("redis-{}-{}", getpid(), workers);
  std::error_code ec;
  fs::remove_all(dir, ec);
  int port = 0;
  TELEMESH_ASSIGN_OR_RETURN(auto redis, StartRedis(dir, port));
  const std::string url = fmt::format("redis://127.0.0.1:{}", port);
  TELEMESH_ASSIGN_OR_RETURN(auto broker, fleet::RedisBroker::Connect(url));
  TELEMESH_ASSIGN_OR_RETURN(auto store, storage::OpenMapStore(url));
  std::vector<std::uint32_t> robots;
  RedisRun run;
  for (const RecordedRobot& rec : recs) {
    TELEMESH_RETURN_IF_ERROR(
        broker->EnsureGroup(fleet::IngestStream(rec.robot), fleet::kSegmentGroup));
    TELEMESH_RETURN_IF_ERROR(
        broker->EnsureGroup(fleet::SegmentedStream(rec.robot), fleet::kReconstructGroup));
    TELEMESH_RETURN_IF_ERROR(Replay(rec, *broker, *store));
    robots.push_back(rec.robot);
    run.scans += rec.stats.frames;
  }
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return MakeError(ErrorCode::kNotFound, "cannot find this program (/proc/self/exe)");
  std::vector<std::unique_ptr<Child>> procs;
  const auto t0 = Clock::now();
  // The workers are stopped at the end (SIGTERM) and die with this process; --idle-exit only
  // bounds them otherwise (segmentation is done long before reconstruction, so it idles).
  for (const char* role : {"segment", "reconstruct"}) {
    for (int k = 0; k < workers; ++k) {
      const std::string name = fmt::format("{}-{}", role, k);
      TELEMESH_ASSIGN_OR_RETURN(
          auto p, Child::Spawn({self.string(), "--threads", "1", "fleet", "worker", "--role", role,
                                "--redis", url, "--consumer", name, "--idle-exit", "600"},
                               dir / (name + ".log")));
      procs.push_back(std::move(p));
    }
  }
  // The backlog's end (bounded: 10 minutes).
  const std::string label = fmt::format("bench fleet: {} worker process(es) per role", workers);
  std::uint64_t last_lag = 0;
  while (MsSince(t0) < 600e3) {
    TELEMESH_ASSIGN_OR_RETURN(const std::uint64_t lag, Backlog(*broker, robots));
    if (lag == 0) {
      run.drained = true;
      break;
    }
    if (lag != last_lag) {
      last_lag = lag;
      const auto total = static_cast<std::int64_t>(2 * (run.scans + recs.size()));
      ctx.Progress(label, total - std::min<std::int64_t>(total, static_cast<std::int64_t>(lag)),
                   total);
    }
    bool all_exited = true;
    for (auto& p : procs) all_exited = all_exited && p->Exited();
    if (all_exited) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  run.wall_s = MsSince(t0) / 1000;
  ctx.Progress(label, 1, 1);
  if (run.drained) run.scans_per_s = static_cast<double>(run.scans) / run.wall_s;
  // Latency with the workers idle, one scan at a time.
  if (run.drained && latency_scans > 0) {
    fleet::RobotSourceOptions so;
    so.pace = 0;
    so.frames = latency_scans;
    TELEMESH_ASSIGN_OR_RETURN(auto source, fleet::OpenRobotSource(LogUri(log, 0), so, ctx.pool));
    TELEMESH_ASSIGN_OR_RETURN(auto client, fleet::RobotClient::Create(*source, *broker, *store));
    const std::vector<std::uint32_t> one = {client->robot()};
    while (true) {
      const auto slot = Clock::now();
      TELEMESH_ASSIGN_OR_RETURN(const bool more, client->Step());
      if (!more) break;
      const auto sent = Clock::now();
      while (MsSince(sent) < 10e3) {
        TELEMESH_ASSIGN_OR_RETURN(const std::uint64_t lag, Backlog(*broker, one));
        if (lag == 0) break;
        std::this_thread::sleep_for(std::chrono::microseconds(500));
      }
      if (MsSince(sent) >= 10e3) {
        std::string what;
        for (const auto& [stream, group] :
             {std::pair{fleet::IngestStream(one[0]), std::string(fleet::kSegmentGroup)},
              std::pair{fleet::SegmentedStream(one[0]), std::string(fleet::kReconstructGroup)}}) {
          auto l = broker->Lag(stream, group);
          if (l)
            what += fmt::format(" {} {}: length {} undelivered {} pending {};", stream, group,
                                l->length, l->undelivered, l->pending);
        }
        ctx.Warn(fmt::format("bench fleet: a scan was not done within 10 s:{}", what));
      }
      run.latency_ms.push_back(MsSince(sent));
      const double left = 100 - MsSince(slot);
      if (left > 0) std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(left));
    }
  }
  for (auto& p : procs) p->Stop();
  broker.reset();
  store.reset();
  redis->Stop();
  fs::remove_all(dir, ec);
  return run;
}

// Least-squares slope of y over x (0 for fewer than two distinct x).
double Slope(const std::vector<double>& x, const std::vector<double>& y) {
  const std::size_t n = x.size();
  if (n < 2) return 0;
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mx += x[i];
    my += y[i];
  }
  mx /= static_cast<double>(n);
  my /= static_cast<double>(n);
  double sxy = 0, sxx = 0;
  for (std::size_t i = 0; i < n; ++i) {
    sxy += (x[i] - mx) * (y[i] - my);
    sxx += (x[i] - mx) * (x[i] - mx);
  }
  return sxx > 0 ? sxy / sxx : 0;
}

Status AddPipelineCases(const SuiteContext& ctx, BenchReport& report) {
  const bool quick = ctx.options.quick;
  LogSpec spec;
  if (quick) {
    spec.robots = 1;
    spec.seconds = 3;
  }
  TELEMESH_ASSIGN_OR_RETURN(const fs::path log, FleetLog(ctx, spec));
  std::error_code ec;
  fs::create_directories(Scratch(), ec);
  report.input()["fleet_log"] = {
      {"dir", log.string()},
      {"robots", spec.robots},
      {"seconds", spec.seconds},
      {"lidar_hz", 10},
      {"camera_hz", spec.camera_hz},
      {"about",
       "written by sim::FleetWriter (telemesh simulate fleet), HDL-32E with its noise, "
       "three cameras per robot, IMU-GPS"}};
  fleet::RobotClientConfig client;
  report.config()["image_hz"] = client.image_hz;
  std::vector<RecordedRobot> recs;
  for (int r = 0; r < spec.robots; ++r) {
    TELEMESH_ASSIGN_OR_RETURN(RecordedRobot rec, RecordRobot(ctx, log, r, client));
    ctx.Progress("bench fleet: encoding the robots' uplinks", r + 1, spec.robots);
    recs.push_back(std::move(rec));
  }

  // Reconstruction and the store, one worker; AddScan alone; the uplink's parts.
  const std::string rcase = "fleet log robot 0";
  TELEMESH_ASSIGN_OR_RETURN(const LocalRun policy, RunLocal(recs[0], false, "policy"));
  fleet::WorkerConfig wc;
  TELEMESH_ASSIGN_OR_RETURN(const ScanParts parts, MeasureScans(recs[0], wc));
  report.config()["reconstruct_max_range_m"] = wc.max_range_m;
  report.config()["node_size_m"] = wc.terrain.node_size_m;
  {
    const SampleStats t = Summarize(policy.reconstruct_ms);
    const SampleStats s = Summarize(policy.store_ms);
    const SampleStats a = Summarize(parts.add_scan_ms);
    report.Add(rcase, "telemesh", "reconstruct_ms", t.median, "ms", "worker");
    report.Add(rcase, "telemesh", "reconstruct_ms_p90", t.p90, "ms", "worker");
    report.Add(rcase, "telemesh", "store_ms", s.median, "ms", "worker");
    report.Add(rcase, "telemesh", "add_scan_ms", a.median, "ms", "terrain-builder");
    report.Add(rcase, "telemesh", "add_scan_ms_p90", a.p90, "ms", "terrain-builder");
    report.Add(rcase, "telemesh", "save_state_ms", Summarize(parts.save_state_ms).median, "ms",
               "terrain-builder");
    report.Add(rcase, "telemesh", "write_view_ms", Summarize(parts.write_view_ms).median, "ms",
               "terrain-builder");
    report.Add(rcase, "telemesh", "dirty_nodes", Summarize(parts.dirty_nodes).median, "nodes",
               "terrain-builder");
    report.Add(BenchRecord{rcase, "seed-003", "reconstruct_ms", 35, "ms", true, ""});
    ctx.Info(fmt::format(
        "bench fleet: reconstruction {:.1f} ms per scan (median, p90 {:.1f}; store {:.1f} ms), "
        "AddScan alone {:.1f} ms, over {} scans; per scan, the {:.0f} nodes it changed: states "
        "saved {:.1f} ms, views written {:.1f} ms",
        t.median, t.p90, s.median, a.median, t.n, Summarize(parts.dirty_nodes).median,
        Summarize(parts.save_state_ms).median, Summarize(parts.write_view_ms).median));
  }
  // Uplink per robot at the default image rate.
  {
    const std::string ucase = "uplink per robot";
    std::uint64_t bytes = 0, frames = 0;
    for (const RecordedRobot& r : recs) {
      bytes += r.stats.bytes;
      frames += r.stats.frames;
    }
    const double robot_s = static_cast<double>(frames) / recs[0].rate_hz;
    const double pf = static_cast<double>(parts.frames) / recs[0].rate_hz;
    const double mb_s = static_cast<double>(bytes) / 1e6 / robot_s;
    report.Add(ucase, "telemesh", "uplink_mb_s", mb_s, "MB/s");
    report.Add(ucase, "telemesh", "uplink_mb_s", static_cast<double>(parts.lidar_bytes) / 1e6 / pf,
               "MB/s", "lidar");
    report.Add(ucase, "telemesh", "uplink_mb_s", static_cast<double>(parts.image_bytes) / 1e6 / pf,
               "MB/s", "images");
    report.Add(ucase, "baseline", "uplink_mb_s",
               static_cast<double>(parts.float_zstd_bytes) / 1e6 / pf, "MB/s", "float-xyz+zstd");
    report.Add(ucase, "telemesh", "kb_per_scan",
               static_cast<double>(parts.lidar_bytes) / 1e3 / static_cast<double>(parts.frames),
               "KB", "lidar");
    report.Add(
        ucase, "baseline", "kb_per_scan",
        static_cast<double>(parts.float_zstd_bytes) / 1e3 / static_cast<double>(parts.frames), "KB",
        "float-xyz+zstd");
    report.Add(BenchRecord{ucase, "seed-003", "uplink_mb_s", 4.3, "MB/s", true, ""});
    ctx.Info(fmt::format("bench fleet: uplink {:.2f} MB/s per robot ({:.2f} Lidar, {:.2f} images)",
                         mb_s, static_cast<double>(parts.lidar_bytes) / 1e6 / pf,
                         static_cast<double>(parts.image_bytes) / 1e6 / pf));
  }
  // The sending policy against refreshing every update, on the same scans.
  {
    TELEMESH_ASSIGN_OR_RETURN(const LocalRun every, RunLocal(recs[0], true, "every"));
    const std::string pcase = "sending policy robot 0";
    report.Add(pcase, "telemesh", "views", static_cast<double>(policy.reconstruct.views), "",
               "policy");
    report.Add(pcase, "telemesh", "view_mb",
               static_cast<double>(policy.reconstruct.view_bytes) / 1e6, "MB", "policy");
    report.Add(pcase, "telemesh", "views", static_cast<double>(every.reconstruct.views), "",
               "every-update");
    report.Add(pcase, "telemesh", "view_mb",
               static_cast<double>(every.reconstruct.view_bytes) / 1e6, "MB", "every-update");
    const double saved = every.reconstruct.view_bytes
                             ? 1.0 - static_cast<double>(policy.reconstruct.view_bytes) /
                                         static_cast<double>(every.reconstruct.view_bytes)
                             : 0.0;
    report.Add(pcase, "telemesh", "ratio_saved", saved, "", "policy");
    ctx.Info(fmt::format(
        "bench fleet: sending policy {} views ({:.1f} MB), every update {} ({:.1f} "
        "MB): {:.0f} % of the bytes saved",
        policy.reconstruct.views, static_cast<double>(policy.reconstruct.view_bytes) / 1e6,
        every.reconstruct.views, static_cast<double>(every.reconstruct.view_bytes) / 1e6,
        100 * saved));
  }

  // Worker processes on Redis.
  if (access(kRedisServer, X_OK) != 0) {
    ctx.Warn(
        fmt::format("bench fleet: {} not found: the Redis workers case is skipped", kRedisServer));
  } else {
    const std::string wcase = fmt::format("redis workers {} robots", spec.robots);
    report.config()["latency_scans"] = quick ? 5 : 20;
    for (const int n : {1, 2, 4}) {
      TELEMESH_ASSIGN_OR_RETURN(const RedisRun run, RunRedis(ctx, recs, log, n, quick ? 5 : 20));
      const std::string variant = fmt::format("{}-per-role", n);
      if (!run.drained) {
        ctx.Warn(fmt::format("bench fleet: {} with {} worker(s) per role did not drain in {:.0f} s",
                             wcase, n, run.wall_s));
        continue;
      }
      report.Add(wcase, "telemesh", "scans_per_s", run.scans_per_s, "scans/s", variant);
      const SampleStats l = Summarize(run.latency_ms);
      report.Add(wcase, "telemesh", "latency_ms", l.median, "ms", variant);
      report.Add(wcase, "telemesh", "latency_ms_p90", l.p90, "ms", variant);
      ctx.Info(
          fmt::format("bench fleet: {} worker process(es) per role: {} scans in {:.1f} s = "
                      "{:.1f} scans/s; latency {:.0f} ms (median, p90 {:.0f})",
                      n, run.scans, run.wall_s, run.scans_per_s, l.median, l.p90));
    }
  }

  // Sustained: the robots in real time from the log, one process.
  {
    fleet::FleetRunConfig rc;
    for (int r = 0; r < spec.robots; ++r) rc.sources.push_back(LogUri(log, r));
    rc.source_options.pace = 1;
    const fs::path db = Scratch() / fmt::format("sustained-{}.sqlite", getpid());
    fs::remove(db, ec);
    rc.store = db.string();
    std::vector<double> ts, backlog;
    const auto t0 = Clock::now();
    const double run_s = spec.seconds;
    rc.progress = [&](const std::string& line) {
      // "fleet run: T s, R robot(s) running, backlog N entries"
      int running = 0;
      unsigned long long lag = 0;
      double t = 0;
      if (std::sscanf(line.c_str(), "fleet run: %lf s, %d robot(s) running, backlog %llu", &t,
                      &running, &lag) == 3 &&
          running > 0) {
        ts.push_back(MsSince(t0) / 1000);
        backlog.push_back(static_cast<double>(lag));
      }
      ctx.Progress("bench fleet: robots sustained in real time",
                   std::min<std::int64_t>(static_cast<std::int64_t>(MsSince(t0) / 1000),
                                          static_cast<std::int64_t>(run_s)),
                   static_cast<std::int64_t>(run_s) + 1);
    };
    TELEMESH_ASSIGN_OR_RETURN(const fleet::FleetRunStats st, fleet::RunFleet(rc, ctx.pool));
    ctx.Progress("bench fleet: robots sustained in real time", 1, 1);
    fs::remove(db, ec);
    fs::remove(db.string() + "-wal", ec);
    fs::remove(db.string() + "-shm", ec);
    const std::string scase = fmt::format("sustained {} robots 10 Hz", spec.robots);
    std::uint64_t frames = 0;
    for (const auto& r : st.robots) frames += r.frames;
    const double slope = Slope(ts, backlog);
    const double final_backlog = backlog.empty() ? 0 : backlog.back();
    report.Add(scase, "telemesh", "max_backlog", static_cast<double>(st.max_lag), "entries");
    report.Add(scase, "telemesh", "final_backlog", final_backlog, "entries");
    report.Add(scase, "telemesh", "backlog_slope", slope, "entries/s");
    // RunFleet drains for at most 60 s after the robots stopped: what was left then.
    report.Add(scase, "telemesh", "backlog_after_drain", static_cast<double>(st.final_lag),
               "entries");
    report.Add(scase, "telemesh", "drain_s", st.wall_s - (ts.empty() ? 0 : ts.back()), "s");
    report.Add(scase, "telemesh", "scans", static_cast<double>(frames), "scans");
    report.config()["sustained_workers"] = fmt::format("{} segment, {} reconstruct (threads)",
                                                       rc.segment_workers, rc.reconstruct_workers);
    nlohmann::json series = nlohmann::json::array();
    for (std::size_t i = 0; i < ts.size(); ++i)
      series.push_back({{"t_s", ts[i]}, {"backlog", backlog[i]}});
    report.config()["backlog_series"] = series;
    ctx.Info(fmt::format(
        "bench fleet: {}: {} scans, backlog max {} final {} (slope {:.2f} entries "
        "per second), drained in {:.1f} s more",
        scase, frames, st.max_lag, final_backlog, slope, st.wall_s - (ts.empty() ? 0 : ts.back())));
  }
  return {};
}

}  // namespace pipeline_cases
}  // namespace

Status RunFleetSuite(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const int scans = options.repetitions > 0 ? options.repetitions : (options.quick ? 6 : 30);
  std::vector<Cloud> sim_clouds;
  TELEMESH_RETURN_IF_ERROR(SimulatedScans(ctx, scans, sim_clouds));
  std::size_t points = 0;
  for (const Cloud& c : sim_clouds) points += c.points.size();
  const std::string sim_case = "hdl-32e sim";
  report.input()["sim"] = fmt::format(
      "{} HDL-32E revolutions of the fleet simulator (3 robots on the terrain, range noise and "
      "dropouts on), motion-compensated, {:.0f} points per scan on average",
      scans, static_cast<double>(points) / static_cast<double>(scans));
  report.config()["scans"] = scans;
  report.config()["threads_segmentation"] = 1;
  report.Add(sim_case, "telemesh", "points_per_scan",
             static_cast<double>(points) / static_cast<double>(scans), "points");
  BenchRecord seed{sim_case, "seed-003", "segment_ms", 2.7, "ms", true, "vertical-line"};
  report.Add(seed);

  const struct {
    const char* variant;
    fleet::GroundMethod method;
  } methods[] = {{"vertical-line", fleet::GroundMethod::kVerticalLine},
                 {"patch-planes", fleet::GroundMethod::kPatchPlanes}};
  for (const auto& m : methods) {
    fleet::GroundConfig cfg;
    cfg.method = m.method;
    std::vector<double> ms;
    Pooled pooled;
    RunOurs(sim_clouds, cfg, true, ms, pooled);
    AddScores(report, sim_case, "telemesh", m.variant, ms, pooled);
    ctx.Info(fmt::format(
        "bench fleet: {} {}: {:.2f} ms per scan (median, one thread), precision {:.4f} recall "
        "{:.4f} F1 {:.4f}",
        sim_case, m.variant, Summarize(ms).median, pooled.Precision(), pooled.Recall(),
        pooled.F1()));
  }

  // Airborne ISPRS samples: the patch method (the vertical-line method needs a sensor).
  std::vector<Cloud> isprs;
  const fs::path isprs_dir = fs::path(options.data_dir) / "pcl_isprs_terrain_ground";
  const std::string isprs_case = "isprs airborne";
  if (fs::exists(isprs_dir)) {
    TELEMESH_RETURN_IF_ERROR(IsprsSamples(isprs_dir, options.quick, isprs));
    std::vector<std::string> names;
    std::size_t n = 0;
    for (const Cloud& c : isprs) {
      names.push_back(c.name);
      n += c.points.size();
    }
    report.input()["isprs"] = {{"dir", isprs_dir.string()}, {"samples", names}, {"points", n}};
    std::vector<double> ms;
    Pooled pooled;
    for (const Cloud& c : isprs) {
      RunOurs({c}, AirborneConfig(), false, ms, pooled);
    }
    AddScores(report, isprs_case, "telemesh", "patch-planes", ms, pooled);
    ctx.Info(fmt::format(
        "bench fleet: {} patch-planes: {:.2f} ms per sample, precision {:.4f} recall {:.4f} F1 "
        "{:.4f}",
        isprs_case, Summarize(ms).median, pooled.Precision(), pooled.Recall(), pooled.F1()));
  } else {
    ctx.Warn(
        fmt::format("bench fleet: {} not found: the airborne case is skipped", isprs_dir.string()));
  }

  if (options.peers) {
    const fs::path peer = options.pcl_peer.empty()
                              ? fs::path()
                              : fs::path(options.pcl_peer).parent_path() / "telemesh_pcl_ground";
    if (peer.empty() || !fs::exists(peer)) {
      ctx.Warn(
          "bench fleet: PCL peer skipped: telemesh_pcl_ground not built (libpcl-dev was not found "
          "at build time)");
    } else {
      const std::string lidar_params =
          "--max-window 6 --slope 0.3 --initial-distance 0.15 --max-distance 2.0 --cell 1.0";
      const std::string air_params =
          "--max-window 20 --slope 1.0 --initial-distance 0.5 --max-distance 3.0 --cell 1.0";
      report.config()["pcl_pmf_lidar"] = lidar_params;
      report.config()["pcl_pmf_airborne"] = air_params;
      ctx.Info("bench fleet: PCL ProgressiveMorphologicalFilter on the simulated scans");
      std::vector<double> ms;
      Pooled pooled;
      // The filter takes seconds per scan: it runs on the first scans only (their median).
      const std::size_t pcl_scans = std::min<std::size_t>(sim_clouds.size(), options.quick ? 1 : 5);
      report.config()["pcl_scans"] = pcl_scans;
      const std::vector<Cloud> pcl_clouds(
          sim_clouds.begin(), sim_clouds.begin() + static_cast<std::ptrdiff_t>(pcl_scans));
      if (RunPcl(ctx, peer, pcl_clouds, "sim", lidar_params, ms, pooled)) {
        AddScores(report, sim_case, "pcl", "pmf", ms, pooled);
        ctx.Info(fmt::format("bench fleet: {} pcl pmf: {:.1f} ms per scan, F1 {:.4f}", sim_case,
                             Summarize(ms).median, pooled.F1()));
      }
      if (!isprs.empty()) {
        std::vector<double> ams;
        Pooled apooled;
        if (RunPcl(ctx, peer, isprs, "isprs", air_params, ams, apooled)) {
          AddScores(report, isprs_case, "pcl", "pmf", ams, apooled);
          ctx.Info(fmt::format("bench fleet: {} pcl pmf: {:.1f} ms per sample, F1 {:.4f}",
                               isprs_case, Summarize(ams).median, apooled.F1()));
        }
      }
      report.AddSpeedRatios("telemesh", "pcl", "segment_ms", "", {"vertical-line", "patch-planes"});
    }
  }
  return pipeline_cases::AddPipelineCases(ctx, report);
}

}  // namespace telemesh::harness
