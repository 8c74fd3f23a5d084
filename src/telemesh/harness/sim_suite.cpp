// bench sim: how fast the virtual studio renders, per sensor profile. One "frame" is one camera's
// depth image (with noise) plus its colour image; the front-back rig renders two per frame set.
// Then the robots' HDL-32E (one revolution per frame: revolutions_per_s) and the fleet's real-time
// factor (3 robots: Lidar, three 640x480 cameras at 10 Hz and the IMU truth, computed but not
// written).
#include <chrono>
#include <fstream>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "telemesh/core/process_cpu.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/sim/fleet.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::harness {
namespace {

struct SimCase {
  std::string profile;
  sim::ColorMode color;
};

std::string ColorLabel(const sim::SensorProfile& p, sim::ColorMode mode) {
  if (mode == sim::ColorMode::kNone) return "no colour";
  const PinholeIntrinsics& k =
      mode == sim::ColorMode::kRegistered ? p.depth_camera.intrinsics : p.color_camera.intrinsics;
  return fmt::format("colour {}x{}{}", k.width, k.height,
                     mode == sim::ColorMode::kRegistered ? " registered" : "");
}

// The 1-minute load average (Linux), or -1: on a shared machine it says how much of the cores the
// run could have.
double LoadAverage() {
  std::ifstream f("/proc/loadavg");
  double load = -1;
  if (f) f >> load;
  return f ? load : -1.0;
}

// The HDL-32E on the terrain (one revolution = 69,440 rays against the BVH), and the fleet's
// real-time factor.
Status RunBenchLidar(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  sim::FleetConfig cfg;
  cfg.robots = 3;
  auto fleet = sim::Fleet::Create(cfg, ctx.pool);
  if (!fleet) return Unexpected(fleet.error());
  sim::Fleet& f = **fleet;
  const int revs = options.repetitions > 0 ? options.repetitions : (options.quick ? 10 : 50);
  io::LidarScan scan;
  std::vector<double> ms;
  std::size_t points = 0;
  f.Scan(0, 0, ctx.pool, scan);  // warm-up
  const double cpu0 = ProcessCpuMs();
  for (int i = 0; i < revs; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    f.Scan(i % 3, i + 1, ctx.pool, scan);
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    points += scan.cloud.size();
  }
  const double cpu_ms = (ProcessCpuMs() - cpu0) / revs;
  const std::string name = "hdl-32e";
  const double median = Summarize(ms).median;
  report.AddFrameTimes(name, "telemesh", ms);
  report.Add(name, "telemesh", "revolutions_per_s", 1000.0 / median, "1/s");
  report.Add(name, "telemesh", "cpu_ms_per_revolution", cpu_ms, "ms");
  report.Add(name, "telemesh", "points_per_revolution", static_cast<double>(points) / revs,
             "points");
  ctx.Info(
      fmt::format("bench sim: hdl-32e: {:.2f} ms per revolution (wall, median, {} threads), {:.2f} "
                  "ms CPU, {:.0f} "
                  "points",
                  median, ctx.pool.threads(), cpu_ms, static_cast<double>(points) / revs));
  // Fleet: 3 robots, each step = one revolution + 3 camera images per robot + 20 IMU truth samples.
  const int steps = options.quick ? 5 : 20;
  ColorImage image;
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < steps; ++k) {
    for (int r = 0; r < cfg.robots; ++r) {
      f.Scan(r, k, ctx.pool, scan);
      for (int c = 0; c < sim::kFleetCameras; ++c) f.RenderCamera(r, c, k * 0.1, ctx.pool, image);
      Eigen::Vector3d a, w;
      for (int i = 0; i < 20; ++i) f.ImuTruth(r, k * 0.1 + i * 0.005, a, w);
    }
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double factor = steps * 0.1 / wall_s;
  report.Add("fleet 3 robots", "telemesh", "real_time_factor", factor, "x");
  ctx.Info(fmt::format(
      "bench sim: fleet of 3 robots: {:.2f}x real time (Lidar + 3 cameras at 10 Hz, not written)",
      factor));
  return {};
}

}  // namespace

Status RunSimSuite(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const int frames = options.repetitions > 0 ? options.repetitions : (options.quick ? 20 : 120);
  const int warmup = 3;
  const std::vector<SimCase> cases = {
      {"kinect-v2", sim::ColorMode::kRegistered},  {"kinect-v2", sim::ColorMode::kNative},
      {"kinect-v2", sim::ColorMode::kNone},        {"kinect-v1", sim::ColorMode::kNative},
      {"realsense-d435", sim::ColorMode::kNative}, {"zed-mini", sim::ColorMode::kNative},
  };
  report.input()["scene"] = "studio, front-back rig (2 cameras), motion wave, 1 person, room";
  report.input()["frame"] = "one camera: depth with noise + colour (per case)";
  report.config()["frame_sets"] = frames;
  report.config()["load_average_1min_at_start"] = LoadAverage();
  for (const SimCase& c : cases) {
    sim::StudioConfig cfg;
    cfg.profile = c.profile;
    cfg.color = c.color;
    auto studio = sim::Studio::Create(cfg, ctx.pool);
    if (!studio) return Unexpected(studio.error());
    sim::Studio& s = **studio;
    const sim::SensorProfile& p = s.profile();
    const std::string name =
        fmt::format("{} depth {}x{} + {}", c.profile, p.depth_camera.intrinsics.width,
                    p.depth_camera.intrinsics.height, ColorLabel(p, c.color));
    FrameSet set;
    std::vector<double> ms;
    double cpu0 = 0;
    const double cams = static_cast<double>(s.rig().size());
    for (int i = 0; i < warmup + frames; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      TELEMESH_RETURN_IF_ERROR(s.Render(i, ctx.pool, set));
      const double dt =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (i >= warmup) ms.push_back(dt / cams);
      if (i + 1 == warmup) cpu0 = ProcessCpuMs();
    }
    const double cpu_ms = (ProcessCpuMs() - cpu0) / (frames * cams);
    report.AddFrameTimes(name, "telemesh", ms);
    report.Add(name, "telemesh", "cpu_ms_per_frame", cpu_ms, "ms");
    ctx.Info(fmt::format("bench sim: {}: {:.2f} ms per camera frame (wall, median), {:.2f} ms CPU",
                         name, Summarize(ms).median, cpu_ms));
  }
  return RunBenchLidar(ctx, report);
}

}  // namespace telemesh::harness
