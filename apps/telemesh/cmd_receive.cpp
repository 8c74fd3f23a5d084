// telemesh receive --from URL --out DIR: subscribes to a relay room, decodes every sender's mesh
// frames and writes them as GLB with their textures; prints latency, bitrate and losses.
#include <algorithm>
#include <atomic>
#include <csignal>
#include <filesystem>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "stream_options.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/pipeline/live.hpp"

namespace telemesh::app {
namespace {

struct ReceiveArgs {
  std::string from;
  std::string token;
  std::string out;
  std::string name = "telemesh receive";
  std::string ca_file;
  std::string stats_json;
  int frames = 0;
  int write_every = 1;
  double idle_timeout_s = 10;
  std::uint32_t max_kbps = 0;
  bool udp = false;
};

std::atomic<bool> g_receive_stop{false};
void OnReceiveSignal(int) { g_receive_stop = true; }

int RunReceive(const ReceiveArgs& args) {
  if (!args.out.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(args.out, ec);
    if (ec) return Fail(Error{ErrorCode::kIo, fmt::format("{}: {}", args.out, ec.message())});
  }
  codec::Hello hello;
  hello.role = codec::Role::kViewer;
  hello.token = args.token;
  hello.name = args.name;
  hello.max_kbps = args.max_kbps;
  transport::ClientOptions client_options;
  client_options.ca_file = args.ca_file;
  client_options.udp = args.udp;
  auto client =
      transport::Client::Connect(args.from, hello, std::chrono::seconds(10), client_options);
  if (!client) return Fail(client.error().WithContext("receive: " + RedactUrl(args.from)));
  spdlog::info("receive: watching {} as viewer {}", RedactUrl(args.from), (*client)->client_id());
  std::signal(SIGINT, OnReceiveSignal);
  std::signal(SIGTERM, OnReceiveSignal);
  pipeline::LiveReceiveOptions options;
  options.frames = args.frames;
  options.idle_timeout =
      std::chrono::milliseconds(static_cast<std::int64_t>(args.idle_timeout_s * 1000));
  options.stop = &g_receive_stop;
  int written = 0, seen = 0;
  Status write_error;
  auto last_log = std::chrono::steady_clock::now();
  auto stats = pipeline::RunLiveReceiver(**client, options, [&](const pipeline::ReceivedFrame& f) {
    if (!args.out.empty() && write_error && seen++ % std::max(args.write_every, 1) == 0) {
      const auto path =
          std::filesystem::path(args.out) /
          fmt::format("frame_{:06d}_sender{}_tier{}.glb", f.sequence, f.sender_id, f.tier);
      const ColorImage* tex = f.frame.texture.empty() ? nullptr : &f.frame.texture;
      write_error = io::WriteGlb(path, f.frame.mesh, tex);
      if (write_error) ++written;
    }
    if (std::chrono::steady_clock::now() - last_log > std::chrono::seconds(2)) {
      last_log = std::chrono::steady_clock::now();
      spdlog::info(
          "receive: sender {} tier {} frame {}: {} triangles, {:.1f} KB, decoded in {:.2f} ms",
          f.sender_id, f.tier, f.sequence, f.frame.mesh.num_triangles(),
          static_cast<double>(f.frame.sizes.total()) / 1000.0, f.decode_ms);
    }
  });
  (*client)->Close();
  if (!stats) return Fail(stats.error());
  if (!write_error) return Fail(write_error.error());
  const auto latency = harness::Summarize(stats->latency_ms);
  const auto decode = harness::Summarize(stats->decode_ms);
  const double mbps =
      stats->wall_s > 0 ? static_cast<double>(stats->bytes) * 8e-6 / stats->wall_s : 0;
  spdlog::info(
      "receive: {} frames in {:.1f} s, {:.2f} Mbit/s; latency capture to decoded: median {:.1f} ms "
      "(p90 {:.1f}); decode median {:.2f} ms; {} frames lost; {} written to {}",
      stats->frames, stats->wall_s, mbps, latency.median, latency.p90, decode.median, stats->gaps,
      written, args.out.empty() ? "(nowhere)" : args.out);
  // Audio against the meshes: its stamps rise, and every mesh frame has audio within a frame.
  const auto& at = stats->audio_times_ns;
  const bool audio_monotonic = std::is_sorted(at.begin(), at.end());
  double worst_gap_ms = 0;
  for (std::int64_t t : stats->frame_times_ns) {
    if (at.empty()) break;
    auto it = std::lower_bound(at.begin(), at.end(), t);
    double gap = 1e18;
    if (it != at.end()) gap = static_cast<double>(*it - t);
    if (it != at.begin()) gap = std::min(gap, static_cast<double>(t - *(it - 1)));
    worst_gap_ms = std::max(worst_gap_ms, gap * 1e-6);
  }
  if (!at.empty()) {
    spdlog::info(
        "receive: {} audio packets ({:.1f} s), stamps {}; audio within {:.1f} ms of every mesh "
        "frame",
        at.size(), static_cast<double>(stats->audio_samples) / 48000.0,
        audio_monotonic ? "rising" : "NOT rising", worst_gap_ms);
  }
  if (!args.stats_json.empty()) {
    nlohmann::json doc = {{"frames", stats->frames},
                          {"seconds", stats->wall_s},
                          {"mbit_per_s", mbps},
                          {"latency_ms_median", latency.median},
                          {"latency_ms_p90", latency.p90},
                          {"decode_ms_median", decode.median},
                          {"frames_lost", stats->gaps},
                          {"written", written},
                          {"audio_packets", at.size()},
                          {"audio_monotonic", audio_monotonic},
                          {"audio_to_mesh_max_ms", worst_gap_ms}};
    if (int rc = WriteJson(doc, args.stats_json); rc != kExitOk) return rc;
  }
  if (stats->frames == 0) {
    return Fail(Error{ErrorCode::kNotFound, "receive: no frame arrived before the idle timeout"});
  }
  return kExitOk;
}

}  // namespace

void RegisterReceive(CLI::App& app) {
  auto args = std::make_shared<ReceiveArgs>();
  CLI::App* sub =
      app.add_subcommand("receive", "Receive a room's live meshes and write them as GLB");
  sub->add_option("--from", args->from,
                  "Relay room URL: ws://HOST:PORT/room/NAME (also wss://, tcp://, tls://)")
      ->required();
  sub->add_option("--token", args->token, "The room's subscribe token (default: none)");
  sub->add_option("--out", args->out,
                  "Write decoded meshes with their textures here as GLB (default: none)");
  sub->add_option("--write-every", args->write_every, "Write every N-th decoded frame")
      ->default_val(1)
      ->check(CLI::PositiveNumber);
  sub->add_option("--frames", args->frames, "Stop after this many decoded frames (0 = no limit)")
      ->default_val(0)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--idle-timeout", args->idle_timeout_s,
                  "Stop when nothing arrives for this many seconds")
      ->default_val(10.0);
  sub->add_option("--max-kbps", args->max_kbps,
                  "Ask the relay for tiers within this bitrate (0 = the best the link holds)")
      ->default_val(0);
  sub->add_option("--name", args->name, "Name shown on the relay's status page")
      ->default_val(args->name);
  sub->add_option("--ca-file", args->ca_file,
                  "wss:// and tls://: trust this PEM certificate or CA (default: the system's)");
  sub->add_option("--stats-json", args->stats_json,
                  "Write the receive statistics here as JSON (default: none)");
  sub->add_flag("--udp", args->udp,
                "Take mesh frames and audio over UDP when the relay offers it (serve --udp-port); "
                "a lost datagram loses that frame only");
  OnRun(sub, [args] { return RunReceive(*args); });
}

}  // namespace telemesh::app
