// telemesh replay PATH: read a recording (or any source) at the recorded rate (--realtime) or as
// fast as it decodes; report frames/s and, in real time, how late each frame set came (median and
// max, ms).
#include <algorithm>
#include <chrono>
#include <cstdio>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "open_source.hpp"
#include "progress.hpp"
#include "telemesh/io/replay.hpp"

namespace telemesh::app {
namespace {

using Clock = std::chrono::steady_clock;

struct ReplayArgs {
  std::string path;
  bool realtime = false;
  double speed = 1.0;
  bool skip_bad = false;
  std::int64_t frames = 0;
  std::string format;
  bool json = false;
  bool no_progress = false;
};

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

int RunReplay(const ReplayArgs& a) {
  io::SourceOptions source_options;
  source_options.format = a.format;
  auto opened = OpenAnySource(a.path, Pool(), source_options);
  if (!opened) return Fail(opened.error());
  const std::int64_t size = (*opened)->size();
  io::ReplayOptions ro;
  ro.realtime = a.realtime;
  ro.speed = a.speed;
  ro.skip_bad = a.skip_bad;
  io::ReplaySource source(std::move(*opened), ro);
  if (size < 0 && a.frames <= 0) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("{}: the source is endless; give --frames N", a.path)});
  }
  const std::int64_t total = a.frames > 0 && (size < 0 || a.frames < size) ? a.frames : size;
  spdlog::info("replay: {}", source.Describe());
  Progress progress("replay", total, !a.no_progress && !a.json);
  std::vector<double> late_ms;
  std::int64_t sets = 0, frames = 0, t_first = 0, t_last = 0;
  Clock::time_point wall0;
  FrameSet set;
  const auto start = Clock::now();
  while (a.frames <= 0 || sets < a.frames) {
    auto more = source.Next(set);
    if (!more) return Fail(more.error());
    if (!*more) break;
    const auto now = Clock::now();
    if (sets == 0) {
      wall0 = now;
      t_first = set.t_ns;
    } else if (a.realtime) {
      // When the set was due on the recorded clock (scaled by --speed), measured from the first
      // set's return.
      const double due_ns = static_cast<double>(set.t_ns - t_first) / a.speed;
      const double late =
          std::chrono::duration<double, std::milli>(now - wall0).count() - due_ns * 1e-6;
      late_ms.push_back(std::max(0.0, late));
    }
    t_last = set.t_ns;
    ++sets;
    frames += static_cast<std::int64_t>(set.frames.size());
    progress.Update(sets);
  }
  progress.Finish();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  for (const io::BadFrame& b : source.bad_frames()) {
    spdlog::warn("bad frame at position {}: {}", b.position, b.error.message);
  }
  if (sets == 0) return Fail(Error{ErrorCode::kNotFound, a.path + ": no frames to replay"});
  const double sets_per_s = seconds > 0 ? static_cast<double>(sets) / seconds : 0.0;
  const double span_s = static_cast<double>(t_last - t_first) * 1e-9;
  const double recorded_hz = sets > 1 && span_s > 0 ? static_cast<double>(sets - 1) / span_s : 0.0;
  const double late_median = Percentile(late_ms, 0.5);
  const double late_max = late_ms.empty() ? 0.0 : *std::max_element(late_ms.begin(), late_ms.end());
  if (a.json) {
    nlohmann::json bad = nlohmann::json::array();
    for (const io::BadFrame& b : source.bad_frames())
      bad.push_back({{"position", b.position}, {"error", b.error.message}});
    nlohmann::json j = {{"path", a.path},
                        {"frame_sets", sets},
                        {"frames", frames},
                        {"seconds", seconds},
                        {"frame_sets_per_s", sets_per_s},
                        {"frames_per_s", seconds > 0 ? static_cast<double>(frames) / seconds : 0.0},
                        {"recorded_span_s", span_s},
                        {"recorded_rate_hz", recorded_hz},
                        {"realtime", a.realtime},
                        {"speed", a.speed},
                        {"bad_frames", bad}};
    if (a.realtime) j["lateness_ms"] = {{"median", late_median}, {"max", late_max}};
    return WriteJson(j, "-");
  }
  std::string line = fmt::format(
      "replayed {} frame set(s), {} frame(s) in {:.2f} s: {:.1f} frame sets/s (recorded at {:.1f} "
      "Hz)",
      sets, frames, seconds, sets_per_s, recorded_hz);
  if (a.realtime) {
    line.append(fmt::format("; real time x{}: lateness median {:.2f} ms, max {:.2f} ms", a.speed,
                            late_median, late_max));
  }
  line.append(fmt::format("; {} bad frame(s)\n", source.bad_frames().size()));
  std::fputs(line.c_str(), stdout);
  return kExitOk;
}

}  // namespace

void RegisterReplay(CLI::App& app) {
  auto a = std::make_shared<ReplayArgs>();
  CLI::App* sub = app.add_subcommand(
      "replay", "read a recording (or any source) in real time or as fast as it decodes");
  sub->add_option("path", a->path, "rig folder, dataset folder, .mkv file or sim:// URL")
      ->required();
  sub->add_flag("--realtime", a->realtime, "pace frame sets to their recorded timestamps");
  sub->add_option("--speed", a->speed, "with --realtime: playback speed (2 = twice as fast)")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 1000.0));
  sub->add_flag("--skip-bad", a->skip_bad, "report frames that fail to read and carry on");
  sub->add_option("--frames", a->frames, "stop after this many frame sets (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--format", a->format,
                  "force the source format (tum, 7scenes, ...; default: detected)");
  sub->add_flag("--json", a->json, "print the summary as JSON");
  sub->add_flag("--no-progress", a->no_progress, "no progress bar");
  OnRun(sub, [a] { return RunReplay(*a); });
}

}  // namespace telemesh::app
