// The relay (docs/relay.md): one listening port that serves wire clients over TCP (first bytes
// "TMSH"), HTTP (GET /status, static files) and WebSocket (/room/<name>), optionally all over TLS.
// Publishers send StreamInfo, mesh frames, audio and map updates into a room; every viewer of the
// room gets them through its own bounded queue (slow viewers lose mesh frames, never stall others).
// No Asio in this header.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "telemesh/codec/wire.hpp"
#include "telemesh/core/expected.hpp"

namespace telemesh::transport {

// A room's tokens; an empty token lets anyone take that role.
struct RoomTokens {
  std::string publish;
  std::string subscribe;
};

// An answer of RelayConfig::http_handler.
struct HttpReply {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
};

// Answers GET/HEAD requests under RelayConfig::http_prefix: the decoded path and the raw query
// (without '?'); nullopt is 404.
using HttpHandler =
    std::function<std::optional<HttpReply>(std::string_view path, std::string_view query)>;

struct RelayConfig {
  std::string bind = "127.0.0.1";  // loopback unless told otherwise
  std::uint16_t port = 0;          // 0: an ephemeral port (port() tells which)
  int threads = 1;                 // io threads
  RoomTokens default_tokens;       // for rooms not in room_tokens
  std::map<std::string, RoomTokens> room_tokens;
  std::string web_root;    // static files for GET (empty: none)
  std::string record_dir;  // record every room's messages here (empty: no recording)
  std::string tls_cert;    // PEM certificate chain and key: the port also speaks TLS
  std::string tls_key;
  codec::WireLimits limits;                        // largest message payloads accepted
  int max_connections_per_address = 64;            // open connections from one IP address
  int max_rooms = 64;                              // rooms open at once
  int max_viewers_per_room = 256;                  //
  std::size_t viewer_queue_bytes = 8u << 20;       // per connection: bytes waiting to be written
  std::size_t viewer_queue_messages = 256;         // per connection: messages waiting
  std::chrono::milliseconds hello_timeout{5000};   // a connection silent this long is closed
  std::chrono::milliseconds stats_interval{1000};  // relay → publisher stats, tier decisions
  std::chrono::milliseconds tier_up_after{5000};   // quiet time without drops before a tier up
  std::chrono::milliseconds duration{0};           // > 0: the relay stops by itself after this
  // > 0: viewers may take their live messages (mesh frames, audio) as fragments over UDP from
  // this port on the bind address (docs/relay.md, "UDP"); 0: no UDP.
  std::uint16_t udp_port = 0;
  // Extra HTTP routes (e.g. a map server's region queries, docs/relay.md "HTTP routes"): GET and
  // HEAD requests whose path starts with `http_prefix` go to `http_handler` on a thread of their
  // own (never an io thread; at most 16 waiting, then 503), and only with `?token=` equal to the
  // subscribe token of room `http_room` (401 otherwise). A body over limits.max_payload is 500.
  std::string http_prefix;
  std::string http_room;
  HttpHandler http_handler;
};

// Reads a token file into `config`: {"default": {"publish": "...", "subscribe": "..."},
// "rooms": {"<room>": {"publish": "...", "subscribe": "..."}}}; both objects are optional.
Status LoadTokenFile(const std::string& path, RelayConfig& config);

class Relay {
 public:
  // Binds, listens and starts the io threads. kIo when the address cannot be bound,
  // kInvalidArgument for a bad bind address or TLS files that do not load.
  static Expected<std::unique_ptr<Relay>> Start(const RelayConfig& config);
  ~Relay();  // Stop()
  Relay(const Relay&) = delete;
  Relay& operator=(const Relay&) = delete;

  std::uint16_t port() const;
  bool tls() const;
  // JSON text: rooms, their senders (streams, bitrates, clock offsets), viewers (tier, queue,
  // drops, latency), connection counts (docs/relay.md, "Status page"). Thread-safe.
  std::string Status() const;
  // Waits until the relay stopped (Stop(), or its duration ran out) or `timeout` passed; true when
  // it has stopped.
  bool WaitFor(std::chrono::milliseconds timeout) const;
  // Closes every connection and joins the io threads. Idempotent.
  void Stop();

  struct Impl;

 private:
  explicit Relay(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::transport
