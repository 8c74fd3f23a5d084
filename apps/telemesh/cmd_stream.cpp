// telemesh stream --source S --to URL: captures from any source `reconstruct` takes, reconstructs,
// textures and encodes every frame set in the tiers its link and cap hold, and publishes them to a
// relay room (docs/streaming.md).
#include <atomic>
#include <csignal>

#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "open_source.hpp"
#include "stream_options.hpp"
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

std::atomic<bool> g_stream_stop{false};
void OnStreamSignal(int) { g_stream_stop = true; }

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
  std::signal(SIGINT, OnStreamSignal);
  std::signal(SIGTERM, OnStreamSignal);
  auto stats = RunSender("stream", **source, sender, **client, args.stream, args.frames,
                         args.realtime, &g_stream_stop);
  if (!stats) return Fail(stats.error());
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
