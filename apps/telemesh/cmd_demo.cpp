// telemesh demo: the main job in one process. The virtual studio (or any source) feeds the
// telepresence capture pipeline frame by frame; each frame is textured, encoded in the tiers the
// viewers' links hold and published to a relay on 127.0.0.1, whose room any viewer can watch
// (`telemesh receive`, or the web viewer the relay serves when it is built).
#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <random>

#include <spdlog/spdlog.h>

#include "capture_options.hpp"
#include "cli.hpp"
#include "mesh_preview.hpp"
#include "open_source.hpp"
#include "stream_options.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/pipeline/live.hpp"
#include "telemesh/sim/sim_source.hpp"
#include "telemesh/transport/relay.hpp"

namespace telemesh::app {
namespace {

struct DemoOptions {
  int frames = 0;  // 0 = run until interrupted
  int port = 8080;
  std::string room = "demo";
  std::string token;                        // empty: a random one
  std::string web;                          // empty: web/dist of the source tree when it is built
  std::string source{sim::kDemoStudioUrl};  // half-size colour, so the render keeps 30 fps
  CaptureOptions capture;
  StreamOptions stream{.audio = "tone:chirp"};
  std::string mesh_out;
  std::string preview;
  bool realtime = true;
};

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

std::string RandomToken() {
  std::random_device rd;
  std::string t;
  const char* digits = "0123456789abcdef";
  for (int i = 0; i < 24; ++i) t += digits[rd() % 16];
  return t;
}

int RunDemo(const DemoOptions& opt) {
  const Parallel& pool = Pool();
  auto source = OpenAnySource(opt.source, pool);
  if (!source) return Fail(source.error());
  spdlog::info("demo: {}", (*source)->Describe());
  auto config = ToSenderConfig(opt.stream, opt.capture);
  if (!config) return Fail(config.error());

  transport::RelayConfig relay_config;
  relay_config.port = static_cast<std::uint16_t>(opt.port);
  const std::string token = opt.token.empty() ? RandomToken() : opt.token;
  relay_config.room_tokens[opt.room] = {token, token};
  relay_config.default_tokens = {RandomToken(), RandomToken()};  // no other room is open
  std::string web = opt.web;
  if (web.empty() && std::filesystem::is_directory(TELEMESH_SOURCE_DIR "/web/dist")) {
    web = TELEMESH_SOURCE_DIR "/web/dist";
  }
  relay_config.web_root = web;
  auto relay = transport::Relay::Start(relay_config);
  if (!relay) return Fail(relay.error());
  const std::string room_url = fmt::format("ws://127.0.0.1:{}/room/{}", (*relay)->port(), opt.room);
  spdlog::info("demo: relay on http://127.0.0.1:{} (status: http://127.0.0.1:{}/status)",
               (*relay)->port(), (*relay)->port());
  if (!web.empty()) {
    spdlog::info("demo: viewer: http://127.0.0.1:{}/?room={}&token={}", (*relay)->port(), opt.room,
                 token);
    spdlog::info("demo: or natively: telemesh receive --from {} --token {}", room_url, token);
  } else {
    spdlog::info(
        "demo: the web viewer is not built (build it with `npm ci && npm run build` in web/, or "
        "run scripts/demo); watch with: telemesh receive --from {} --token {}",
        room_url, token);
  }

  codec::Hello hello;
  hello.role = codec::Role::kPublisher;
  hello.token = token;
  hello.name = "demo";
  auto client = transport::Client::Connect(room_url, hello, std::chrono::seconds(10));
  if (!client) return Fail(client.error());
  pipeline::StreamSender sender((*source)->rig(), *config);

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  pipeline::SenderFrame last;
  auto stats = RunSender("demo", **source, sender, **client, opt.stream, opt.frames, opt.realtime,
                         &g_stop, &last);
  if (!stats) return Fail(stats.error());
  const auto source_ms = harness::Summarize(stats->source_ms);
  spdlog::info(
      "demo: {:.1f} frame sets per second; the source took {:.2f} ms per frame set (median, "
      "p90 {:.2f}), read ahead while the pipeline worked on the one before",
      stats->wall_s > 0 ? stats->frames / stats->wall_s : 0.0, source_ms.median, source_ms.p90);
  if (stats->frames == 0) return Fail(Error{ErrorCode::kNotFound, opt.source + ": no frames"});
  const pipeline::CaptureResult* result =
      last.tiers.empty() ? nullptr : sender.last_result(last.tiers.front().tier);
  if (result && !opt.mesh_out.empty()) {
    if (auto st = io::WritePly(opt.mesh_out, result->mesh); !st) return Fail(st.error());
    spdlog::info("demo: wrote the last mesh to {}", opt.mesh_out);
  }
  if (result && !opt.preview.empty()) {
    // The simulator's world is z-up; datasets come in camera-style frames (y down).
    const bool sim = IsSimSource(opt.source);
    const ColorImage picture =
        RenderMeshPreview(result->mesh, sim ? Eigen::Vector3f(0, 0, 1) : Eigen::Vector3f(0, -1, 0));
    if (auto st = io::WriteColorImage(opt.preview, picture.view()); !st) return Fail(st.error());
    spdlog::info("demo: wrote a picture of the last mesh to {}", opt.preview);
  }
  (*relay)->Stop();
  return kExitOk;
}

}  // namespace

void RegisterDemo(CLI::App& app) {
  auto opt = std::make_shared<DemoOptions>();
  CLI::App* sub =
      app.add_subcommand("demo", "Run the live telepresence demo on the built-in virtual studio");
  sub->add_option("--frames", opt->frames,
                  "Stop after this many frames (0 = run until interrupted)")
      ->default_val(0)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--port", opt->port,
                  "Port of the relay and the viewer on 127.0.0.1 (0 = any free port)")
      ->default_val(8080)
      ->check(CLI::Range(0, 65535));
  sub->add_option("--room", opt->room, "Room the demo publishes to")->default_val(opt->room);
  sub->add_option("--token", opt->token,
                  "The room's token (default: a random one, printed with the viewer's URL)");
  sub->add_option("--web", opt->web,
                  "Folder of the web viewer the relay serves (default: web/dist when built)");
  sub->add_option("--source", opt->source,
                  "Frame source: a sim:// URL (docs/simulator.md) or a dataset folder")
      ->default_val(opt->source);
  AddCaptureOptions(sub, opt->capture);
  AddStreamOptions(sub, opt->stream);
  sub->add_option("--mesh-out", opt->mesh_out,
                  "Write the last frame's mesh to this PLY file (default: none)");
  sub->add_option(
      "--preview", opt->preview,
      "Write shaded views of the last frame's mesh to this PNG or JPEG (default: none)");
  sub->add_flag("!--no-realtime", opt->realtime,
                "Run a live source as fast as possible instead of at 30 fps");
  OnRun(sub, [opt] { return RunDemo(*opt); });
}

}  // namespace telemesh::app
