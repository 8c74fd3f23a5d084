// bench stream: the live stream end to end on this machine, through a relay in this process on
// 127.0.0.1 (real sockets, WebSocket as browsers use it).
//   - sender budget: capture, texture and encode of each frame set of two Kinect v2 (1920x1080
//     colour) with the tiers the sender picks, at 30 fps; median frame time, p90, and the CPU
//     time per frame set as a share of one core;
//   - latency: capture time to decoded at a loopback viewer (relay clock), 30 fps;
//   - fan-out: 32 viewers (31 that receive without decoding, one that decodes for latency): the
//     sender's frame time against none, every viewer's lag in frames, and the decoding viewer's
//     latency when one more viewer reads at only 1 Mbit/s;
//   - demo: what `telemesh demo` runs, live: the simulator renders every frame set as it goes
//     (half-size colour), the sender captures, textures and encodes with audio at 30 fps, and one
//     viewer watches: a native decoding viewer, and the web viewer in headless Chromium (a process
//     of its own, sharing the two cores) where Chromium and web/dist exist.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <thread>

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "telemesh/core/process_cpu.hpp"
#include "telemesh/harness/internal/telepresence.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/io/audio_source.hpp"
#include "telemesh/pipeline/live.hpp"
#include "telemesh/sim/sim_source.hpp"
#include "telemesh/transport/clock.hpp"
#include "telemesh/transport/relay.hpp"

namespace telemesh::harness {
namespace {

using Clock = std::chrono::steady_clock;

// The rendered frame sets again and again, `total` of them, as a live source (size -1).
class LoopSource final : public FrameSource {
 public:
  LoopSource(const StudioCapture& capture, int total) : capture_(capture), total_(total) {}
  const Rig& rig() const override { return capture_.rig; }
  Expected<bool> Next(FrameSet& out) override {
    if (done_ >= total_ || capture_.sets.empty()) return false;
    out = capture_.sets[static_cast<std::size_t>(done_) % capture_.sets.size()];
    out.index = done_++;
    return true;
  }
  std::string Describe() const override { return "rendered studio frame sets, looped"; }

 private:
  const StudioCapture& capture_;
  int total_;
  int done_ = 0;
};

// A viewer that takes every message and notes its lag (relay clock now minus capture time) without
// decoding, reading at most `kbps` (0: as fast as they come).
struct RawViewer {
  std::unique_ptr<transport::Client> client;
  std::vector<double> lag_ms;
  std::size_t bytes = 0;
  double kbps = 0;
  std::thread thread;

  void Run(const std::atomic<bool>& stop) {
    const auto start = Clock::now();
    while (!stop) {
      auto m = client->Receive(std::chrono::milliseconds(50));
      if (!m) break;
      if (!*m) continue;
      bytes += (*m)->bytes.size();
      if ((*m)->header.type == codec::MessageType::kMeshFrame) {
        const std::int64_t now = transport::NowNs() + client->clock_offset_ns();
        lag_ms.push_back(static_cast<double>(now - (*m)->header.capture_time_ns) * 1e-6);
      }
      if (kbps > 0) {  // a slow link: wait until the bytes so far fit the rate
        const auto due = start + std::chrono::microseconds(static_cast<std::int64_t>(
                                     static_cast<double>(bytes) * 8.0 / kbps * 1000.0));
        std::this_thread::sleep_until(due);
      }
    }
  }
};

// A viewer that decodes every frame (pipeline::RunLiveReceiver) on its own thread until `stop`.
struct DecodingViewer {
  std::unique_ptr<transport::Client> client;
  pipeline::LiveReceiveStats stats;
  Status status;
  std::thread thread;

  void Start(std::unique_ptr<transport::Client> c, const std::atomic<bool>& stop) {
    client = std::move(c);
    thread = std::thread([this, &stop] {
      pipeline::LiveReceiveOptions options;
      options.stop = &stop;
      options.idle_timeout = std::chrono::seconds(10);
      auto r = pipeline::RunLiveReceiver(*client, options);
      if (r) {
        stats = std::move(*r);
      } else {
        status = Unexpected(r.error());
      }
    });
  }
  Status Join() {
    if (thread.joinable()) thread.join();
    return status;
  }
  ~DecodingViewer() { (void)Join(); }  // on an early return: once the connection goes idle
};

Expected<std::unique_ptr<transport::Client>> Connect(const std::string& url, codec::Role role,
                                                     const std::string& name,
                                                     int receive_buffer = 0) {
  codec::Hello hello;
  hello.role = role;
  hello.name = name;
  transport::ClientOptions options;
  options.receive_buffer_bytes = receive_buffer;
  return transport::Client::Connect(url, hello, std::chrono::seconds(10), options);
}

struct RunResult {
  pipeline::LiveSendStats sender;
  pipeline::LiveReceiveStats viewer;  // the decoding viewer (none when it was not asked for)
  std::vector<std::vector<double>> raw_lag_ms;
};

// One streaming run: a sender at 30 fps, a decoding viewer (if `decode`), `raw` raw viewers and,
// if `slow_kbps` > 0, one more raw viewer throttled to that rate.
Expected<RunResult> StreamRun(const SuiteContext& ctx, const StudioCapture& capture, int frames,
                              bool decode, int raw, double slow_kbps,
                              const pipeline::SenderConfig& config) {
  transport::RelayConfig rc;
  rc.port = 0;
  auto relay = transport::Relay::Start(rc);
  if (!relay) return Unexpected(relay.error());
  const std::string url = fmt::format("ws://127.0.0.1:{}/room/bench", (*relay)->port());
  std::atomic<bool> stop{false};
  std::vector<std::unique_ptr<RawViewer>> viewers;
  for (int i = 0; i < raw + (slow_kbps > 0 ? 1 : 0); ++i) {
    auto v = std::make_unique<RawViewer>();
    const bool slow = i == raw;
    auto c = Connect(url, codec::Role::kViewer, slow ? "slow viewer" : fmt::format("viewer {}", i),
                     slow ? 64 << 10 : 0);
    if (!c) return Unexpected(c.error());
    v->client = std::move(*c);
    v->kbps = slow ? slow_kbps : 0;
    viewers.push_back(std::move(v));
  }
  for (auto& v : viewers) v->thread = std::thread([&v, &stop] { v->Run(stop); });
  RunResult result;
  DecodingViewer decoder;
  if (decode) {
    auto c = Connect(url, codec::Role::kViewer, "decoding viewer");
    if (!c) return Unexpected(c.error());
    decoder.Start(std::move(*c), stop);
  }
  auto sender_client = Connect(url, codec::Role::kPublisher, "bench sender");
  if (!sender_client) return Unexpected(sender_client.error());
  LoopSource source(capture, frames);
  pipeline::StreamSender sender(capture.rig, config);
  pipeline::LiveSendOptions options;
  options.realtime = true;
  auto sent = pipeline::RunLiveSender(source, sender, **sender_client, ctx.pool, options);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the last frames arrive
  stop = true;
  const Status decoded = decoder.Join();
  for (auto& v : viewers) v->thread.join();
  (*sender_client)->Close();
  if (!sent) return Unexpected(sent.error());
  if (!decoded) return Unexpected(decoded.error());
  result.sender = std::move(*sent);
  result.viewer = std::move(decoder.stats);
  for (auto& v : viewers) result.raw_lag_ms.push_back(std::move(v->lag_ms));
  (*relay)->Stop();
  return result;
}

void ReportSender(BenchReport& report, const std::string& case_name, const std::string& variant,
                  const pipeline::LiveSendStats& s) {
  report.AddFrameTimes(case_name, "telemesh", s.frame_ms, variant);
  const double cpu = Summarize(s.cpu_ms).median;
  report.Add(case_name, "telemesh", "cpu_ms_per_frame", cpu, "ms", variant);
  report.Add(case_name, "telemesh", "core_share_at_30fps", cpu / (1000.0 / 30.0), "", variant);
  report.Add(case_name, "telemesh", "mbit_per_s",
             s.wall_s > 0 ? static_cast<double>(s.bytes) * 8e-6 / s.wall_s : 0, "Mbit/s", variant);
  for (std::size_t t = 0; t < s.tier_frames.size(); ++t) {
    report.Add(case_name, "telemesh", fmt::format("frames_tier_{}", t),
               static_cast<double>(s.tier_frames[t]), "", variant);
  }
}

constexpr const char* kChromium = "/usr/bin/chromium";

// The web viewer in headless Chromium, pointed at a page of the relay; stopped (SIGTERM, then
// SIGKILL after 5 s) and reaped by Stop() or the destructor.
class BrowserViewer {
 public:
  BrowserViewer() = default;
  BrowserViewer(const BrowserViewer&) = delete;
  BrowserViewer& operator=(const BrowserViewer&) = delete;
  ~BrowserViewer() { Stop(); }

  Status Start(const std::string& url) {
    char dir_template[] = "/tmp/telemesh-bench-chromium-XXXXXX";
    if (!mkdtemp(dir_template)) return MakeError(ErrorCode::kIo, "bench stream: mkdtemp failed");
    profile_ = dir_template;
    std::vector<std::string> args = {kChromium,
                                     "--headless",
                                     "--no-sandbox",
                                     "--disable-gpu",
                                     "--enable-unsafe-swiftshader",
                                     "--disable-background-networking",
                                     "--no-first-run",
                                     "--autoplay-policy=no-user-gesture-required",
                                     "--window-size=1280,720",
                                     "--user-data-dir=" + profile_,
                                     url};
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
    const int rc = posix_spawn(&pid_, kChromium, &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
      pid_ = -1;
      return MakeError(ErrorCode::kIo,
                       fmt::format("bench stream: cannot start {}: error {}", kChromium, rc));
    }
    return {};
  }

  void Stop() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      for (int i = 0; i < 50 && waitpid(pid_, &status, WNOHANG) == 0; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      if (waitpid(pid_, &status, WNOHANG) == 0) {
        kill(pid_, SIGKILL);
        waitpid(pid_, &status, 0);
      }
      pid_ = -1;
    }
    if (!profile_.empty()) {
      std::error_code ec;
      std::filesystem::remove_all(profile_, ec);
      profile_.clear();
    }
  }

 private:
  pid_t pid_ = -1;
  std::string profile_;
};

// Busy CPU seconds of the whole machine so far (every process: /proc/stat's first line, less idle
// and iowait), or -1 where /proc/stat cannot be read.
double MachineBusySeconds() {
  std::FILE* f = std::fopen("/proc/stat", "r");
  if (!f) return -1;
  unsigned long long v[8] = {};
  const int n = std::fscanf(f, "cpu %llu %llu %llu %llu %llu %llu %llu %llu", &v[0], &v[1], &v[2],
                            &v[3], &v[4], &v[5], &v[6], &v[7]);
  std::fclose(f);
  if (n < 5) return -1;
  unsigned long long busy = 0;
  for (int i = 0; i < n; ++i) busy += (i == 3 || i == 4) ? 0 : v[i];
  return static_cast<double>(busy) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

struct DemoResult {
  pipeline::LiveSendStats sender;
  double process_cores = 0;           // this process's CPU over the run / wall
  double machine_cores = -1;          // every process on the machine over the run / wall
  pipeline::LiveReceiveStats viewer;  // native viewer
  nlohmann::json browser;             // the browser viewer's row of the relay's status
};

// One demo run of `frames` frame sets: `web_dist` empty for the native viewer, else the browser.
Expected<DemoResult> DemoRun(const SuiteContext& ctx, int frames, const std::string& web_dist) {
  transport::RelayConfig rc;
  rc.port = 0;
  rc.web_root = web_dist;
  rc.room_tokens["demo"] = {"bench", "bench"};
  auto relay = transport::Relay::Start(rc);
  if (!relay) return Unexpected(relay.error());
  const std::string url = fmt::format("ws://127.0.0.1:{}/room/demo", (*relay)->port());
  auto connect = [&](codec::Role role, const char* name) {
    codec::Hello hello;
    hello.role = role;
    hello.name = name;
    hello.token = "bench";
    return transport::Client::Connect(url, hello, std::chrono::seconds(10));
  };
  auto viewer_count = [&] {
    const auto doc = nlohmann::json::parse((*relay)->Status());
    return doc["rooms"].empty() ? std::size_t{0} : doc["rooms"][0]["viewers"].size();
  };
  DemoResult result;
  std::atomic<bool> stop{false};
  DecodingViewer decoder;
  BrowserViewer browser;
  if (web_dist.empty()) {
    auto c = connect(codec::Role::kViewer, "native viewer");
    if (!c) return Unexpected(c.error());
    decoder.Start(std::move(*c), stop);
  }
  auto sender_client = connect(codec::Role::kPublisher, "demo");
  if (!sender_client) return Unexpected(sender_client.error());
  if (!web_dist.empty()) {
    TELEMESH_RETURN_IF_ERROR(browser.Start(
        fmt::format("http://127.0.0.1:{}/?room=demo&token=bench&ui=0", (*relay)->port())));
    for (int i = 0; i < 600 && viewer_count() == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (viewer_count() == 0) {
      return MakeError(ErrorCode::kIo, "bench stream: the browser viewer did not connect in 60 s");
    }
  }
  TELEMESH_ASSIGN_OR_RETURN(auto source, sim::OpenSimSource(sim::kDemoStudioUrl, ctx.pool));
  io::AudioSourceOptions audio_options;
  audio_options.realtime = true;
  audio_options.loop = true;
  audio_options.t_start_ns = transport::NowNs();
  TELEMESH_ASSIGN_OR_RETURN(auto audio, io::OpenAudioSource("tone:chirp", audio_options));
  pipeline::StreamSender sender(source->rig(), pipeline::SenderConfig{});
  pipeline::LiveSendOptions options;
  options.frames = frames;
  options.realtime = true;
  options.audio = audio.get();
  const double self0_ms = ProcessCpuMs();
  const double machine0 = MachineBusySeconds();
  auto sent = pipeline::RunLiveSender(*source, sender, **sender_client, ctx.pool, options);
  const double self_s = (ProcessCpuMs() - self0_ms) * 1e-3;
  const double machine_s = machine0 < 0 ? -1 : MachineBusySeconds() - machine0;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the last frames arrive
  if (!web_dist.empty()) {
    const auto doc = nlohmann::json::parse((*relay)->Status());
    if (!doc["rooms"].empty() && !doc["rooms"][0]["viewers"].empty()) {
      result.browser = doc["rooms"][0]["viewers"][0];
    }
  }
  stop = true;
  const Status decoded = decoder.Join();
  browser.Stop();
  (*sender_client)->Close();
  (*relay)->Stop();
  if (!sent) return Unexpected(sent.error());
  if (!decoded) return Unexpected(decoded.error());
  result.sender = std::move(*sent);
  result.viewer = std::move(decoder.stats);
  if (result.sender.wall_s > 0) {
    result.process_cores = self_s / result.sender.wall_s;
    if (machine_s >= 0) result.machine_cores = machine_s / result.sender.wall_s;
  }
  return result;
}

void ReportDemo(BenchReport& report, const std::string& variant, const DemoResult& r) {
  const auto& s = r.sender;
  report.Add("demo", "telemesh", "achieved_fps", s.wall_s > 0 ? s.frames / s.wall_s : 0, "1/s",
             variant);
  report.AddFrameTimes("demo", "telemesh", s.frame_ms, variant);
  report.Add("demo", "telemesh", "source_ms", Summarize(s.source_ms).median, "ms", variant);
  report.Add("demo", "telemesh", "process_cores", r.process_cores, "", variant);
  if (r.machine_cores >= 0) {
    report.Add("demo", "telemesh", "machine_cores", r.machine_cores, "", variant);
  }
  report.Add("demo", "telemesh", "mbit_per_s",
             s.wall_s > 0 ? static_cast<double>(s.bytes) * 8e-6 / s.wall_s : 0, "Mbit/s", variant);
  for (std::size_t t = 0; t < s.tier_frames.size(); ++t) {
    report.Add("demo", "telemesh", fmt::format("frames_tier_{}", t),
               static_cast<double>(s.tier_frames[t]), "", variant);
  }
}

}  // namespace

Status RunStreamSuite(const SuiteContext& ctx, BenchReport& report) {
  const int rendered = ctx.options.quick ? 8 : 30;
  const int frames = ctx.options.quick ? 60 : 300;
  sim::StudioConfig studio;  // kinect-v2, front-back, wave, noise on
  studio.color = sim::ColorMode::kNative;
  ctx.Info(fmt::format("bench stream: rendering {} studio frame sets with colour", rendered));
  TELEMESH_ASSIGN_OR_RETURN(const StudioCapture capture,
                            RenderStudio(studio, rendered, 0, ctx.pool));
  report.input()["studio"] = {{"profile", studio.profile},
                              {"rig", studio.rig},
                              {"colour", "native (1920x1080 per camera)"},
                              {"rendered", rendered},
                              {"frames_per_run", frames},
                              {"fps", 30},
                              {"relay", "in this process, 127.0.0.1, WebSocket"}};

  pipeline::SenderConfig capped;
  capped.control.max_kbps = 6000;
  const pipeline::SenderConfig uncapped;
  struct Budget {
    const char* variant;
    const pipeline::SenderConfig* config;
  };
  for (const Budget& b : {Budget{"6 Mbit/s cap", &capped}, Budget{"no cap", &uncapped}}) {
    ctx.Info(fmt::format("bench stream: sender budget and latency, {}", b.variant));
    TELEMESH_ASSIGN_OR_RETURN(RunResult r, StreamRun(ctx, capture, frames, true, 0, 0, *b.config));
    ReportSender(report, "sender", b.variant, r.sender);
    const SampleStats lat = Summarize(r.viewer.latency_ms);
    report.Add("latency", "telemesh", "latency_ms", lat.median, "ms", b.variant);
    report.Add("latency", "telemesh", "latency_ms_p90", lat.p90, "ms", b.variant);
    report.Add("latency", "telemesh", "decode_ms", Summarize(r.viewer.decode_ms).median, "ms",
               b.variant);
    report.Add("latency", "telemesh", "frames_lost", static_cast<double>(r.viewer.gaps), "",
               b.variant);
  }
  BenchRecord livevv{
      "latency", "livevv", "latency_ms", 350, "ms", true, "published upper bound (< 350 ms)"};
  report.Add(livevv);

  // Fan-out at one fixed tier (low, the 6 Mbit/s one), so that the runs compare like for like.
  ctx.Info("bench stream: fan-out to 32 viewers");
  pipeline::SenderConfig fixed;
  fixed.tiers = pipeline::ParseTiers("low").value();
  TELEMESH_ASSIGN_OR_RETURN(RunResult alone, StreamRun(ctx, capture, frames, false, 0, 0, fixed));
  TELEMESH_ASSIGN_OR_RETURN(RunResult many, StreamRun(ctx, capture, frames, true, 31, 0, fixed));
  TELEMESH_ASSIGN_OR_RETURN(RunResult slow, StreamRun(ctx, capture, frames, true, 31, 1000, fixed));
  ReportSender(report, "fanout", "0 viewers", alone.sender);
  ReportSender(report, "fanout", "32 viewers", many.sender);
  ReportSender(report, "fanout", "32 viewers + one at 1 Mbit/s", slow.sender);
  const double base = Summarize(alone.sender.frame_ms).median;
  report.Add("fanout", "telemesh", "sender_frame_rise",
             Summarize(many.sender.frame_ms).median / base - 1.0, "", "32 viewers");
  auto worst_lag = [](const RunResult& r, std::size_t n) {
    double worst = 0;
    for (std::size_t i = 0; i < n && i < r.raw_lag_ms.size(); ++i) {
      if (!r.raw_lag_ms[i].empty()) worst = std::max(worst, Summarize(r.raw_lag_ms[i]).p90);
    }
    return worst / (1000.0 / 30.0);
  };
  report.Add("fanout", "telemesh", "max_viewer_lag_frames_p90", worst_lag(many, 31), "frames",
             "32 viewers");
  report.Add("fanout", "telemesh", "max_viewer_lag_frames_p90", worst_lag(slow, 31), "frames",
             "32 viewers + one at 1 Mbit/s");
  report.Add("fanout", "telemesh", "latency_ms", Summarize(many.viewer.latency_ms).median, "ms",
             "32 viewers");
  report.Add("fanout", "telemesh", "latency_ms", Summarize(slow.viewer.latency_ms).median, "ms",
             "32 viewers + one at 1 Mbit/s");
  if (!slow.raw_lag_ms.empty() && !slow.raw_lag_ms.back().empty()) {
    report.Add("fanout", "telemesh", "slow_viewer_frames",
               static_cast<double>(slow.raw_lag_ms.back().size()), "",
               "32 viewers + one at 1 Mbit/s");
  }

  // The demo, live, with one viewer: native, then (where they exist) Chromium and web/dist.
  ctx.Info("bench stream: the demo, live, with a native viewer");
  TELEMESH_ASSIGN_OR_RETURN(DemoResult native, DemoRun(ctx, frames, ""));
  ReportDemo(report, "native viewer", native);
  report.Add("demo", "telemesh", "latency_ms", Summarize(native.viewer.latency_ms).median, "ms",
             "native viewer");
  report.Add("demo", "telemesh", "viewer_frames", static_cast<double>(native.viewer.frames), "",
             "native viewer");
  const std::string web_dist = ctx.options.source_dir + "/web/dist";
  if (access(kChromium, X_OK) == 0 && std::filesystem::exists(web_dist + "/index.html")) {
    ctx.Info("bench stream: the demo, live, with the web viewer in headless Chromium");
    TELEMESH_ASSIGN_OR_RETURN(DemoResult web, DemoRun(ctx, frames, web_dist));
    ReportDemo(report, "browser viewer", web);
    if (web.browser.is_object()) {
      report.Add("demo", "telemesh", "latency_ms", web.browser.value("latency_ms", 0.0), "ms",
                 "browser viewer (relay write)");
      report.Add("demo", "telemesh", "viewer_frames_dropped",
                 web.browser.value("dropped_frames", 0.0), "", "browser viewer");
    }
  } else {
    ctx.Info("bench stream: no /usr/bin/chromium or web/dist: the browser viewer run is skipped");
  }
  return {};
}

}  // namespace telemesh::harness
