// telemesh serve: run the relay (docs/relay.md) until Ctrl-C or --duration: wire clients over TCP,
// WebSocket rooms, the status page and the web viewer's files on one port, optionally over TLS.
#include <chrono>
#include <csignal>

#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "telemesh/transport/relay.hpp"

namespace telemesh::app {
namespace {

struct ServeArgs {
  int port = 7480;
  int udp_port = 0;
  std::string bind = "127.0.0.1";
  std::string web;
  std::string record;
  std::string publish_token;
  std::string subscribe_token;
  std::string tokens;
  std::string tls_cert;
  std::string tls_key;
  double duration_s = 0;
  int threads = 1;
  int max_viewers = 256;
  std::uint32_t max_payload_mb = 16;
};

volatile std::sig_atomic_t g_serve_stop = 0;
void OnServeSignal(int) { g_serve_stop = 1; }

int RunServe(const ServeArgs& a) {
  transport::RelayConfig c;
  c.port = static_cast<std::uint16_t>(a.port);
  c.udp_port = static_cast<std::uint16_t>(a.udp_port);
  c.bind = a.bind;
  c.web_root = a.web;
  c.record_dir = a.record;
  c.threads = a.threads;
  c.max_viewers_per_room = a.max_viewers;
  c.limits.max_payload = a.max_payload_mb << 20;
  c.tls_cert = a.tls_cert;
  c.tls_key = a.tls_key;
  c.duration = std::chrono::milliseconds(static_cast<std::int64_t>(a.duration_s * 1000.0));
  if (!a.tokens.empty()) {
    if (auto st = transport::LoadTokenFile(a.tokens, c); !st) return Fail(st.error());
  }
  // Flags override the file's default tokens.
  if (!a.publish_token.empty()) c.default_tokens.publish = a.publish_token;
  if (!a.subscribe_token.empty()) c.default_tokens.subscribe = a.subscribe_token;
  auto relay = transport::Relay::Start(c);
  if (!relay) return Fail(relay.error());
  const bool tls = (*relay)->tls();
  const std::string host = a.bind.find(':') != std::string::npos ? "[" + a.bind + "]" : a.bind;
  const std::string where = fmt::format("{}:{}", host, (*relay)->port());
  spdlog::info(
      "relay listening on {}: {}://{}/room/NAME (publishers, native viewers), {}://{}/room/NAME "
      "(browsers)",
      where, tls ? "tls" : "tcp", where, tls ? "wss" : "ws", where);
  if (c.udp_port != 0)
    spdlog::info("live messages over UDP for viewers that ask: {}:{}", host, c.udp_port);
  spdlog::info("status: {}://{}/status{}", tls ? "https" : "http", where,
               a.web.empty() ? "" : fmt::format("; web viewer from {}", a.web));
  // Never the tokens themselves: only whether the rooms are open.
  spdlog::info("publishing {}, viewing {}{}{}",
               c.default_tokens.publish.empty() ? "open to anyone" : "needs a token",
               c.default_tokens.subscribe.empty() ? "open to anyone" : "needs a token",
               c.room_tokens.empty()
                   ? ""
                   : fmt::format("; {} room(s) with their own tokens", c.room_tokens.size()),
               a.record.empty() ? "" : fmt::format("; recording into {}", a.record));
  if (a.bind != "127.0.0.1" && a.bind != "::1" && !tls)
    spdlog::warn("serving beyond this host without TLS: tokens travel in clear text");
  std::signal(SIGINT, OnServeSignal);
  std::signal(SIGTERM, OnServeSignal);
  while (!g_serve_stop) {
    if ((*relay)->WaitFor(std::chrono::milliseconds(200))) break;
  }
  const bool interrupted = g_serve_stop != 0;
  (*relay)->Stop();
  spdlog::info("relay stopped ({})", interrupted ? "interrupted" : "duration reached");
  return kExitOk;
}

}  // namespace

void RegisterServe(CLI::App& app) {
  auto args = std::make_shared<ServeArgs>();
  CLI::App* sub =
      app.add_subcommand("serve",
                         "Run the relay: rooms of publishers and viewers, the status page and "
                         "the web viewer's files on one port");
  sub->add_option("--port", args->port,
                  "Port for everything (TCP wire, HTTP, WebSocket, TLS); 0 = any")
      ->default_val(7480)
      ->check(CLI::Range(0, 65535));
  sub->add_option("--udp-port", args->udp_port,
                  "Also send viewers' mesh frames and audio over UDP from this port, to viewers "
                  "that ask (receive --udp); 0 = no UDP")
      ->default_val(0)
      ->check(CLI::Range(0, 65535));
  sub->add_option("--bind", args->bind, "Address to listen on (0.0.0.0 for every interface)")
      ->default_val("127.0.0.1");
  sub->add_option("--web", args->web,
                  "Folder of static files served over HTTP, the web viewer (default: none)")
      ->check(CLI::ExistingDirectory);
  sub->add_option("--record", args->record,
                  "Record every room's messages into DIR/<room>/*.tmrec (default: no recording)");
  sub->add_option(
      "--publish-token", args->publish_token,
      "Token publishers must present in every room (default: none, publishing is open)");
  sub->add_option("--subscribe-token", args->subscribe_token,
                  "Token viewers must present in every room (default: none, viewing is open)");
  sub->add_option(
         "--tokens", args->tokens,
         "JSON file of tokens: {\"default\": {...}, \"rooms\": {\"NAME\": {\"publish\": ..., "
         "\"subscribe\": ...}}} (default: none)")
      ->check(CLI::ExistingFile);
  sub->add_option("--tls-cert", args->tls_cert,
                  "PEM certificate chain: the port also speaks TLS and wss:// (default: no TLS)")
      ->check(CLI::ExistingFile);
  sub->add_option("--tls-key", args->tls_key, "PEM private key of --tls-cert (default: none)")
      ->check(CLI::ExistingFile);
  sub->add_option("--duration", args->duration_s,
                  "Stop by itself after this many seconds (default: 0, run until Ctrl-C)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--threads", args->threads, "Network threads")
      ->default_val(1)
      ->check(CLI::Range(1, 64));
  sub->add_option("--max-viewers", args->max_viewers, "Viewers per room")
      ->default_val(256)
      ->check(CLI::Range(1, 100000));
  sub->add_option("--max-payload-mb", args->max_payload_mb, "Largest message payload accepted, MiB")
      ->default_val(16)
      ->check(CLI::Range(1, 256));
  OnRun(sub, [args] {
    if (args->tls_cert.empty() != args->tls_key.empty()) {
      spdlog::error("serve: --tls-cert and --tls-key go together");
      return kExitUsage;
    }
    return RunServe(*args);
  });
}

}  // namespace telemesh::app
