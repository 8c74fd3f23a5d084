// telemesh stream --source S --to URL: captures from any source `reconstruct` takes, reconstructs,
// textures and encodes every frame set in the tiers its link and cap hold, and publishes them to a
// relay room (docs/streaming.md).
#include <atomic>
#include <csignal>

#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "open_source.hpp"
#include "stream_options.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/pipeline/live.hpp"

namespace telemesh::app {
namespace {

struct StreamArgs {
  std::string source = "sim://studio?rig=front-back&motion=wave&profile=kinect-v2";
  std::string to;
  std::string token;
  std::string name = "telemesh stream";
  std::string ca_file;
  int frames = 0;
  bool realtime = true;
  CaptureOptions capture;
  StreamOptions stream;
};

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

int RunStream(const StreamArgs& args) {
  const Parallel& pool = Pool();
  auto config = ToSenderConfig(args.stream, args.capture);
  if (!config) return Fail(config.error());
  auto source = OpenAnySource(args.source, pool);
  if (!source) return Fail(source.error());
  spdlog::info("stream: {}", (*source)->Describe());
  codec::Hello hello;
  hello.role = codec::Role::kPublisher;
  hello.token = args.token;
  hello.name = args.name;
  transport::ClientOptions client_options;
  client_options.ca_file = args.ca_file;
  auto client =
      transport::Client::Connect(args.to, hello, std::chrono::seconds(10), client_options);
  if (!client) return Fail(client.error().WithContext("stream: " + RedactUrl(args.to)));
  spdlog::info("stream: publishing to {} as sender {}", RedactUrl(args.to), (*client)->client_id());
  pipeline::StreamSender sender((*source)->rig(), *config);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  pipeline::LiveSendOptions options;
  options.frames = args.frames;
  options.realtime = args.realtime && (*source)->size() < 0;
  options.stop = &g_stop;
  auto audio = OpenStreamAudio(args.stream);
  if (!audio) return Fail(audio.error());
  options.audio = audio->get();
  options.audio_bitrate_bps = args.stream.audio_kbps * 1000;
  if (*audio) spdlog::info("stream: audio: {}", (*audio)->Describe());
  auto last_log = std::chrono::steady_clock::now();
  auto stats = pipeline::RunLiveSender(
      **source, sender, **client, pool, options, [&](const pipeline::SenderFrame& f) {
        if (std::chrono::steady_clock::now() - last_log < std::chrono::seconds(2)) return;
        last_log = std::chrono::steady_clock::now();
        std::string tiers;
        for (const auto& t : f.tiers) {
          tiers += fmt::format(" {} {:.1f} KB ({:.1f} ms + {:.1f} ms)", sender.tiers()[t.tier].name,
                               static_cast<double>(t.bytes) / 1000.0, t.capture_ms, t.encode_ms);
        }
        spdlog::info("stream: frame {:.1f} ms;{}; {:.0f} kbit/s, {} KB queued", f.total_ms, tiers,
                     (*client)->send_kbps(), (*client)->queued_bytes() / 1000);
      });
  (*client)->Close();
  if (!stats) return Fail(stats.error());
  const auto ms = harness::Summarize(stats->frame_ms);
  const auto cpu = harness::Summarize(stats->cpu_ms);
  std::string per_tier;
  for (std::size_t t = 0; t < stats->tier_frames.size(); ++t) {
    if (stats->tier_frames[t])
      per_tier += fmt::format(" {} {}", sender.tiers()[t].name, stats->tier_frames[t]);
  }
  spdlog::info(
      "stream: {} frame sets in {:.1f} s, {:.2f} Mbit/s; median frame {:.2f} ms (p90 {:.2f}), "
      "CPU {:.2f} ms per frame set; tiers:{}; {} messages dropped by a full send queue",
      stats->frames, stats->wall_s,
      stats->wall_s > 0 ? static_cast<double>(stats->bytes) * 8e-6 / stats->wall_s : 0.0, ms.median,
      ms.p90, cpu.median, per_tier, stats->dropped);
  return kExitOk;
}

}  // namespace

void RegisterStream(CLI::App& app) {
  auto args = std::make_shared<StreamArgs>();
  CLI::App* sub = app.add_subcommand("stream", "Capture and publish live meshes to a relay room");
  sub->add_option("--source", args->source,
                  "Frame source: a sim:// URL (docs/simulator.md) or a dataset folder")
      ->default_val(args->source);
  sub->add_option("--to", args->to,
                  "Relay room URL: ws://HOST:PORT/room/NAME (also wss://, tcp://, tls://)")
      ->required();
  sub->add_option("--token", args->token, "The room's publish token (default: none)");
  sub->add_option("--name", args->name, "Name shown on the relay's status page")
      ->default_val(args->name);
  sub->add_option("--ca-file", args->ca_file,
                  "wss:// and tls://: trust this PEM certificate or CA (default: the system's)");
  sub->add_option("--frames", args->frames, "Stop after this many frame sets (0 = all)")
      ->default_val(0)
      ->check(CLI::NonNegativeNumber);
  sub->add_flag("!--no-realtime", args->realtime,
                "Send a live source as fast as possible instead of at 30 fps");
  AddCaptureOptions(sub, args->capture);
  AddStreamOptions(sub, args->stream);
  OnRun(sub, [args] { return RunStream(*args); });
}

}  // namespace telemesh::app
