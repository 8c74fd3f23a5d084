// telemesh bench sim: how fast the virtual studio renders, per sensor profile. One "frame" is one camera's depth
// image (with noise) plus its colour image; the front-back rig renders two per frame set.
#include <chrono>
#include <ctime>
#include <fstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "bench.hpp"
#include "cli.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::app {
namespace {

struct SimCase {
  std::string profile;
  sim::ColorMode color;
};

std::string ColorLabel(const sim::SensorProfile& p, sim::ColorMode mode) {
  if (mode == sim::ColorMode::kNone) return "no colour";
  const PinholeIntrinsics& k =
      mode == sim::ColorMode::kRegistered ? p.depth_camera.intrinsics : p.color_camera.intrinsics;
  return fmt::format("colour {}x{}{}", k.width, k.height, mode == sim::ColorMode::kRegistered ? " registered" : "");
}

// CPU time of the whole process (all threads), in ms: on a shared machine it says what the work costs even when
// other processes take the cores.
double ProcessCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

// The 1-minute load average (Linux), or -1: on a shared machine it says how much of the cores the run could have.
double LoadAverage() {
  std::ifstream f("/proc/loadavg");
  double load = -1;
  if (f) f >> load;
  return f ? load : -1.0;
}

}  // namespace

int RunBenchSim(const BenchOptions& options, BenchReport& report) {
  const int frames = options.repetitions > 0 ? options.repetitions : (options.quick ? 20 : 120);
  const int warmup = 3;
  const std::vector<SimCase> cases = {
      {"kinect-v2", sim::ColorMode::kRegistered}, {"kinect-v2", sim::ColorMode::kNative},
      {"kinect-v2", sim::ColorMode::kNone},       {"kinect-v1", sim::ColorMode::kNative},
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
    auto studio = sim::Studio::Create(cfg, Pool());
    if (!studio) return Fail(studio.error());
    sim::Studio& s = **studio;
    const sim::SensorProfile& p = s.profile();
    const std::string name = fmt::format("{} depth {}x{} + {}", c.profile, p.depth_camera.intrinsics.width,
                                         p.depth_camera.intrinsics.height, ColorLabel(p, c.color));
    FrameSet set;
    std::vector<double> ms;
    double cpu0 = 0;
    const double cams = static_cast<double>(s.rig().size());
    for (int i = 0; i < warmup + frames; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      if (Status st = s.Render(i, Pool(), set); !st) return Fail(st.error());
      const double dt = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (i >= warmup) ms.push_back(dt / cams);
      if (i + 1 == warmup) cpu0 = ProcessCpuMs();
    }
    const double cpu_ms = (ProcessCpuMs() - cpu0) / (frames * cams);
    report.AddFrameTimes(name, "telemesh", ms);
    report.Add(name, "telemesh", "cpu_ms_per_frame", cpu_ms, "ms");
    spdlog::info("bench sim: {}: {:.2f} ms per camera frame (wall, median), {:.2f} ms CPU", name,
                 Summarize(ms).median, cpu_ms);
  }
  return kExitOk;
}

}  // namespace telemesh::app
