// bench fleet: ground segmentation of the robots' HDL-32E scans. Both methods of fleet/ground.hpp
// on simulated revolutions of the fleet (range noise and dropouts on), one thread, scored against
// the simulator's labels (1 = ground); on the ISPRS airborne samples (unordered) for the patch
// method. With --peers, PCL's ProgressiveMorphologicalFilter (bench/peers/pcl_ground.cpp) on the
// same clouds in the same run.
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/fleet/georef.hpp"
#include "telemesh/fleet/ground.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/sim/fleet.hpp"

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
  return {};
}

}  // namespace telemesh::harness
