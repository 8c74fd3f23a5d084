// The relay (docs/relay.md). One coroutine per connection in the manner of Beast's awaitable
// examples: it detects the protocol (TLS, wire, HTTP, WebSocket), reads the hello and then the
// client's messages; a second coroutine per connection writes its queue. Every message a
// publisher sends is encoded once (capture time on the relay clock) into one immutable shared
// buffer that every viewer's queue references.
#include <openssl/crypto.h>
#include <openssl/rand.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "telemesh/codec/fragments.hpp"
#include "telemesh/codec/messages.hpp"
#include "telemesh/transport/clock.hpp"
#include "telemesh/transport/internal/asio.hpp"
#include "telemesh/transport/internal/peer.hpp"
#include "telemesh/transport/relay.hpp"
#include "telemesh/transport/udp.hpp"

#include <boost/asio/ip/udp.hpp>
#include <boost/asio/thread_pool.hpp>

namespace telemesh::transport {

std::int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

namespace {

using namespace internal;
namespace fs = std::filesystem;
using codec::MessageType;

constexpr std::int64_t kUnknownRtt = std::numeric_limits<std::int64_t>::max();
constexpr std::chrono::milliseconds kLinger{1000};

// Constant-time token comparison: the time taken does not tell how much of a guess was right.
bool TokenMatches(const std::string& expected, const std::string& given) {
  if (expected.empty()) return true;
  if (given.size() != expected.size()) return false;
  return CRYPTO_memcmp(expected.data(), given.data(), expected.size()) == 0;
}

std::uint64_t StreamKey(std::uint32_t sender, std::uint32_t stream) {
  return (static_cast<std::uint64_t>(sender) << 32) | stream;
}

Delivery DeliveryOf(MessageType t) {
  switch (t) {
    case MessageType::kMeshFrame:
      return Delivery::kMesh;
    case MessageType::kAudio:
      return Delivery::kAudio;
    case MessageType::kMapUpdate:
      return Delivery::kReliable;
    default:
      return Delivery::kAlways;
  }
}

std::shared_ptr<const std::vector<std::uint8_t>> Share(std::vector<std::uint8_t> bytes) {
  return std::make_shared<const std::vector<std::uint8_t>>(std::move(bytes));
}

template <typename M>
std::shared_ptr<const std::vector<std::uint8_t>> JsonMessage(MessageType type, const M& m) {
  return Share(codec::MakeJsonMessage(type, m));
}

std::int64_t ReadCaptureTime(const std::vector<std::uint8_t>& bytes) {
  std::int64_t t = 0;
  if (bytes.size() >= 32) {
    std::uint64_t u = 0;
    for (int i = 7; i >= 0; --i) u = (u << 8) | bytes[24 + static_cast<std::size_t>(i)];
    t = static_cast<std::int64_t>(u);
  }
  return t;
}

// One connection after its hello.
struct Peer {
  Peer(const asio::any_io_executor& ex, std::size_t max_bytes, std::size_t max_messages)
      : wake(ex), linger(ex), queue(max_bytes, max_messages) {}

  std::uint32_t id = 0;
  codec::Role role = codec::Role::kViewer;
  std::string name;
  std::string room;
  std::string address;
  std::int64_t connected_ns = 0;
  Event wake;    // the writer waits on it
  Event linger;  // the writer's grace period before closing; the reader ends it early

  std::mutex mu;  // guards everything below
  DeliveryQueue queue;
  bool closing = false;  // write what is queued (an error, a bye), then close
  bool gone = false;     // the peer went away: stop writing
  std::uint64_t sent_messages = 0;
  std::uint64_t sent_bytes = 0;
  RateMeter drain;
  double latency_ms = 0;  // relay clock at write minus capture time, last mesh frame
  // Viewers: the tier taken now, one asked for (Control "tier"), a bitrate cap.
  std::uint32_t tier = 0;
  std::optional<std::uint32_t> asked_tier;
  bool tier_restart = false;  // Control "auto": the next decision starts from the best tier
  std::uint32_t max_kbps = 0;
  std::uint64_t drops_seen = 0;  // dropped_frames() at the last tier decision
  std::int64_t last_drop_ns = 0;
  std::int64_t last_tier_change_ns = 0;
  // UDP (docs/relay.md, "UDP"): the key offered, and where live messages go once subscribed.
  std::uint32_t udp_key = 0;
  std::optional<asio::ip::udp::endpoint> udp_to;
  // Viewers: where each map stream (StreamInfo kind "map") stands; absent means kWaiting.
  enum class MapPhase : std::uint8_t { kWaiting, kSnapshot, kLive };
  std::map<std::uint64_t, MapPhase> map_phase;
};

// A map stream's update for viewer `v` (docs/relay.md, "Map snapshots"): a viewer that joined
// later takes nothing of the stream until a snapshot starts (flags snapshot + keyframe), then the
// snapshot's continuations and every delta after it; a viewer already in step skips snapshots
// that others asked for. Called with the room's lock held (updates of a room arrive in order).
bool TakesMapUpdate(Peer& v, std::uint64_t key, std::uint16_t flags) {
  using Phase = Peer::MapPhase;
  const bool snapshot = (flags & codec::kFlagSnapshot) != 0;
  const bool start = snapshot && (flags & codec::kFlagKeyframe) != 0;
  std::lock_guard lock(v.mu);
  auto [it, inserted] = v.map_phase.try_emplace(key, Phase::kWaiting);
  Phase& phase = it->second;
  if (start) {
    if (phase == Phase::kLive) return false;
    phase = Phase::kSnapshot;
    return true;
  }
  if (snapshot) return phase == Phase::kSnapshot;
  if (phase == Phase::kWaiting) return false;
  phase = Phase::kLive;
  return true;
}

// Queues under the peer's lock and wakes its writer on the writer's executor.
EnqueueResult Deliver(const std::shared_ptr<Peer>& p, Queued q, bool keyframe) {
  EnqueueResult r;
  {
    std::lock_guard lock(p->mu);
    if (p->closing || p->gone) return EnqueueResult::kDropped;
    r = p->queue.Push(std::move(q), keyframe);
  }
  if (r == EnqueueResult::kQueued) asio::post(p->wake.executor(), [p] { p->wake.NotifyHere(); });
  return r;
}

// Replaces the queue with one last message (an error) and closes after it.
void CloseWith(const std::shared_ptr<Peer>& p,
               std::shared_ptr<const std::vector<std::uint8_t>> last) {
  {
    std::lock_guard lock(p->mu);
    if (p->closing || p->gone) return;
    p->queue.Clear();
    if (last) (void)p->queue.Push(Queued{std::move(last), 0, Delivery::kAlways}, false);
    p->closing = true;
  }
  asio::post(p->wake.executor(), [p] { p->wake.NotifyHere(); });
}

std::shared_ptr<const std::vector<std::uint8_t>> ErrorMsg(std::string code, std::string text) {
  return JsonMessage(MessageType::kError, codec::ErrorMessage{std::move(code), std::move(text)});
}

struct StreamState {
  codec::StreamInfo info;
  std::shared_ptr<const std::vector<std::uint8_t>> info_message;  // re-sent to late viewers
  RateMeter rate;
  std::uint64_t messages = 0;
  std::uint64_t last_frame = 0;  // the sender's mesh frame count at this stream's last frame
};

// A sender may advertise more tiers than it encodes (it encodes at most two, chosen per frame):
// viewers are served from the tiers that carried one of the sender's last kActiveTierFrames mesh
// frames (every advertised tier before the sender has sent that many).
constexpr std::uint64_t kActiveTierFrames = 8;

struct Sender {
  std::shared_ptr<Peer> peer;
  std::map<std::uint32_t, StreamState> streams;
  std::vector<std::uint32_t> mesh_tiers;  // sorted, distinct
  std::uint64_t mesh_frames = 0;          // mesh frames received from this sender
  // Relay clock minus the sender's, from the clock sample with the smallest round trip.
  std::int64_t offset_ns = 0;
  std::int64_t offset_rtt_ns = kUnknownRtt;
  // The sender's last stats (its send time and our receive time), echoed in our stats.
  std::int64_t last_stats_client_ns = 0;
  std::int64_t last_stats_relay_ns = 0;
  std::FILE* record = nullptr;
  std::string record_path;
};

// The tier a viewer taking `tier` gets from a sender: the best one it has at or below the
// viewer's quality (>= tier), else its smallest.
std::uint32_t EffectiveTier(std::uint32_t tier, const std::vector<std::uint32_t>& tiers) {
  for (std::uint32_t t : tiers)
    if (t >= tier) return t;
  return tiers.empty() ? tier : tiers.back();
}

struct Room {
  std::string name;
  std::mutex mu;  // guards senders and viewers; taken before any peer's mutex
  std::map<std::uint32_t, Sender> senders;
  std::vector<std::shared_ptr<Peer>> viewers;
};

}  // namespace

struct Relay::Impl {
  RelayConfig config;
  std::optional<asio::io_context> context;
  std::optional<tcp::acceptor> acceptor;
  std::optional<asio::ssl::context> ssl;
  std::optional<asio::steady_timer> ticker;
  std::vector<std::thread> threads;
  std::atomic<std::uint32_t> next_id{1};
  fs::path web_root;  // canonical, empty when none
  std::int64_t start_ns = 0;
  std::uint16_t port = 0;

  mutable std::mutex mu;  // rooms, per-address counts
  std::map<std::string, std::shared_ptr<Room>> rooms;
  std::map<std::string, int> per_address;
  std::uint64_t connections_total = 0;
  std::uint64_t rejected = 0;
  std::map<std::uint32_t, std::weak_ptr<Peer>> udp_viewers;  // by client id, while offered

  std::optional<asio::thread_pool> http_pool;  // runs config.http_handler
  std::atomic<int> http_waiting{0};

  std::optional<asio::ip::udp::socket> udp;
  std::mutex udp_mu;  // sends from every writer's strand
  std::atomic<std::uint32_t> udp_message_id{1};
  std::vector<std::uint8_t> udp_datagram;  // under udp_mu

  mutable std::mutex stop_mu;
  mutable std::condition_variable stop_cv;
  bool stopped = false;
  std::atomic<bool> stop_requested{false};

  const RoomTokens& TokensFor(const std::string& room) const {
    auto it = config.room_tokens.find(room);
    return it == config.room_tokens.end() ? config.default_tokens : it->second;
  }
  void RequestStop();
  asio::awaitable<void> Accept();
  asio::awaitable<void> Tick();
  asio::awaitable<void> ReceiveUdp();
  void SendUdp(const std::vector<std::uint8_t>& message, const asio::ip::udp::endpoint& to);
  asio::awaitable<void> HandleConnection(tcp::socket socket);
  template <class S>
  asio::awaitable<void> Serve(S stream, beast::flat_buffer buffer,
                              std::shared_ptr<tcp::socket*> watched, asio::steady_timer& watchdog,
                              std::string address, bool over_limit);
  template <class S>
  asio::awaitable<void> ServeHttp(S& stream, const http::request<http::string_body>& req);
  asio::awaitable<HttpReply> CallHttpHandler(std::string_view target);
  template <class Io>
  asio::awaitable<void> RunSession(std::shared_ptr<Io> io, asio::steady_timer& watchdog,
                                   std::string address, std::string url_room, bool over_limit);
  template <class Io>
  asio::awaitable<void> Writer(std::shared_ptr<Io> io, std::shared_ptr<Peer> peer);
  std::string StatusJson() const;
  void SendPublisherStats(Room& room, Sender& s, std::int64_t now) const;
  void DecideTiers(Room& room, std::int64_t now) const;
  void Record(Sender& s, const std::vector<std::uint8_t>& bytes) const;
  void OpenRecording(Sender& s, const std::string& room) const;
};

namespace {

// Why a hello is refused, or empty.
struct Refusal {
  std::string code;
  std::string text;
};

}  // namespace

void Relay::Impl::RequestStop() {
  if (stop_requested.exchange(true)) return;
  asio::post(*context, [this] {
    error_code ec;
    if (acceptor) acceptor->close(ec);
    if (udp) udp->close(ec);
    if (ticker) ticker->cancel();
    context->stop();
  });
}

asio::awaitable<void> Relay::Impl::Accept() {
  for (;;) {
    error_code ec;
    tcp::socket socket = co_await acceptor->async_accept(asio::make_strand(*context),
                                                         asio::redirect_error(kAwait, ec));
    if (ec) {
      if (!acceptor->is_open()) co_return;
      continue;  // e.g. too many open files: keep serving the others
    }
    asio::co_spawn(socket.get_executor(), HandleConnection(std::move(socket)), asio::detached);
  }
}

asio::awaitable<void> Relay::Impl::HandleConnection(tcp::socket socket) {
  error_code ec;
  const auto endpoint = socket.remote_endpoint(ec);
  if (ec) co_return;
  socket.set_option(tcp::no_delay(true), ec);
  const std::string address = endpoint.address().to_string();
  bool over_limit = false;
  {
    std::lock_guard lock(mu);
    ++connections_total;
    over_limit = ++per_address[address] > config.max_connections_per_address;
  }
  struct Release {
    Impl* self;
    std::string address;
    ~Release() {
      std::lock_guard lock(self->mu);
      if (--self->per_address[address] <= 0) self->per_address.erase(address);
    }
  } release{this, address};

  // The hello timeout: a connection that has not said hello (or finished its HTTP request) in
  // time is closed. `watched` follows the socket as it moves into a TLS or WebSocket stream.
  auto watched = std::make_shared<tcp::socket*>(&socket);
  asio::steady_timer watchdog(socket.get_executor());
  watchdog.expires_after(config.hello_timeout);
  watchdog.async_wait([watched](error_code e) {
    if (e || !*watched) return;
    error_code ignored;
    (*watched)->close(ignored);
  });

  beast::flat_buffer buffer;
  auto first = buffer.prepare(4096);
  const std::size_t n = co_await socket.async_read_some(first, asio::redirect_error(kAwait, ec));
  if (ec) co_return;
  buffer.commit(n);
  const auto* bytes = static_cast<const std::uint8_t*>(buffer.cdata().data());
  if (bytes[0] == 0x16) {  // a TLS ClientHello record
    if (!ssl) co_return;
    SslStream tls(std::move(socket), *ssl);
    *watched = &tls.next_layer();
    const std::size_t used = co_await tls.async_handshake(
        asio::ssl::stream_base::server, buffer.cdata(), asio::redirect_error(kAwait, ec));
    if (ec) co_return;
    buffer.consume(used);
    co_await Serve(std::move(tls), std::move(buffer), watched, watchdog, address, over_limit);
  } else {
    co_await Serve(std::move(socket), std::move(buffer), watched, watchdog, address, over_limit);
  }
  *watched = nullptr;
}

template <class S>
asio::awaitable<void> Relay::Impl::Serve(S stream, beast::flat_buffer buffer,
                                         std::shared_ptr<tcp::socket*> watched,
                                         asio::steady_timer& watchdog, std::string address,
                                         bool over_limit) {
  *watched = &LowestSocket(stream);
  error_code ec;
  while (buffer.size() < 4) {
    const std::size_t n =
        co_await stream.async_read_some(buffer.prepare(4096), asio::redirect_error(kAwait, ec));
    if (ec) co_return;
    buffer.commit(n);
  }
  const auto* bytes = static_cast<const std::uint8_t*>(buffer.cdata().data());
  if (std::equal(bytes, bytes + 4, "TMSH")) {
    auto io = std::make_shared<RawIo<S>>(std::move(stream), config.limits);
    *watched = &io->socket();
    io->Preload(std::span<const std::uint8_t>(bytes, buffer.size()));
    co_await RunSession(io, watchdog, address, "", over_limit);
    *watched = nullptr;
    co_return;
  }
  http::request_parser<http::string_body> parser;
  parser.body_limit(0);
  parser.header_limit(16 * 1024);
  co_await http::async_read(stream, buffer, parser, asio::redirect_error(kAwait, ec));
  if (ec) co_return;
  http::request<http::string_body> req = parser.release();
  const std::string target(req.target());
  if (websocket::is_upgrade(req)) {
    std::string room;
    const std::string path = target.substr(0, target.find('?'));
    if (path.rfind("/room/", 0) == 0) room = path.substr(6);
    websocket::stream<S> ws(std::move(stream));
    *watched = &beast::get_lowest_layer(ws);
    if (room.empty()) {
      // Not a room: answer the handshake with 404.
      http::response<http::string_body> res{http::status::not_found, req.version()};
      res.set(http::field::content_type, "text/plain");
      res.body() = "not a room: use /room/<name>\n";
      res.prepare_payload();
      co_await http::async_write(ws.next_layer(), res, asio::redirect_error(kAwait, ec));
      co_return;
    }
    websocket::stream_base::timeout timeouts =
        websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.handshake_timeout = std::chrono::seconds(2);
    ws.set_option(timeouts);
    co_await ws.async_accept(req, asio::redirect_error(kAwait, ec));
    if (ec) co_return;
    auto io = std::make_shared<WsIo<S>>(std::move(ws), config.limits);
    *watched = &io->socket();
    co_await RunSession(io, watchdog, address, room, over_limit);
    *watched = nullptr;
    co_return;
  }
  watchdog.cancel();
  if (over_limit) co_return;
  co_await ServeHttp(stream, req);
}

namespace {

// Percent-decodes a URL path; false for a malformed escape or a decoded NUL.
bool PercentDecode(std::string_view in, std::string& out) {
  out.clear();
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i] != '%') {
      out.push_back(in[i]);
      continue;
    }
    if (i + 2 >= in.size()) return false;
    auto hex = [](char c) -> int {
      if (c >= '0' && c <= '9') return c - '0';
      if (c >= 'a' && c <= 'f') return c - 'a' + 10;
      if (c >= 'A' && c <= 'F') return c - 'A' + 10;
      return -1;
    };
    const int hi = hex(in[i + 1]), lo = hex(in[i + 2]);
    if (hi < 0 || lo < 0) return false;
    const char c = static_cast<char>(hi * 16 + lo);
    if (c == '\0') return false;
    out.push_back(c);
    i += 2;
  }
  return true;
}

std::string_view ContentType(const fs::path& p) {
  const std::string ext = p.extension().string();
  if (ext == ".html" || ext == ".htm") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript";
  if (ext == ".css") return "text/css";
  if (ext == ".json") return "application/json";
  if (ext == ".wasm") return "application/wasm";
  if (ext == ".png") return "image/png";
  if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".glb") return "model/gltf-binary";
  if (ext == ".txt") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

// Resolves a request path under `root`: 403 for anything that could leave it ("..", backslashes,
// absolute paths after decoding, symlinks pointing out), 404 when there is no such file.
http::status ResolveStatic(const fs::path& root, std::string_view target, fs::path& out) {
  if (root.empty()) return http::status::not_found;
  std::string path;
  if (!PercentDecode(target.substr(0, target.find_first_of("?#")), path))
    return http::status::forbidden;
  if (path.empty() || path[0] != '/' || path.find('\\') != std::string::npos ||
      path.find("//") != std::string::npos)
    return http::status::forbidden;
  std::string rel = path.substr(1);
  for (std::size_t start = 0; start <= rel.size();) {
    const std::size_t end = std::min(rel.find('/', start), rel.size());
    const std::string_view part = std::string_view(rel).substr(start, end - start);
    if (part == ".." || part == ".") return http::status::forbidden;
    start = end + 1;
  }
  if (rel.empty() || rel.back() == '/') rel += "index.html";
  std::error_code ec;
  const fs::path resolved = fs::canonical(root / rel, ec);
  if (ec) return http::status::not_found;
  // canonical() follows symlinks: the file must still be inside the root.
  const auto [r, f] = std::mismatch(root.begin(), root.end(), resolved.begin(), resolved.end());
  if (r != root.end()) return http::status::forbidden;
  if (!fs::is_regular_file(resolved, ec)) return http::status::not_found;
  out = resolved;
  return http::status::ok;
}

// The value of `key` in a URL query ("a=1&token=x"), percent-decoded; nullopt when absent or
// malformed.
std::optional<std::string> QueryValue(std::string_view query, std::string_view key) {
  for (std::size_t start = 0; start <= query.size();) {
    const std::size_t end = std::min(query.find('&', start), query.size());
    const std::string_view item = query.substr(start, end - start);
    const std::size_t eq = item.find('=');
    if (item.substr(0, eq) == key) {
      std::string value;
      if (eq == std::string_view::npos) return value;
      if (!PercentDecode(item.substr(eq + 1), value)) return std::nullopt;
      return value;
    }
    start = end + 1;
  }
  return std::nullopt;
}

}  // namespace

// Off the io threads: the handler may read a database. The token is checked here, before it runs.
asio::awaitable<HttpReply> Relay::Impl::CallHttpHandler(std::string_view target) {
  const std::size_t q = target.find('?');
  const std::string_view query = q == std::string_view::npos ? "" : target.substr(q + 1);
  std::string path;
  if (!PercentDecode(target.substr(0, q), path))
    co_return HttpReply{400, "text/plain", "malformed path\n"};
  const std::optional<std::string> token = QueryValue(query, "token");
  if (!TokenMatches(TokensFor(config.http_room).subscribe, token.value_or("")))
    co_return HttpReply{401, "text/plain", "wrong or missing token\n"};
  if (http_waiting.fetch_add(1) >= 16) {
    http_waiting.fetch_sub(1);
    co_return HttpReply{503, "text/plain", "busy\n"};
  }
  const std::string query_text(query);
  HttpReply reply = co_await asio::co_spawn(
      http_pool->get_executor(),
      [this, &path, &query_text]() -> asio::awaitable<HttpReply> {
        std::optional<HttpReply> r;
        try {
          r = config.http_handler(path, query_text);
        } catch (const std::exception& e) {
          r = HttpReply{500, "text/plain", std::string(e.what()) + "\n"};
        }
        co_return r ? std::move(*r) : HttpReply{404, "text/plain", "not found\n"};
      },
      kAwait);
  http_waiting.fetch_sub(1);
  if (reply.body.size() > config.limits.max_payload)
    reply = HttpReply{500, "text/plain", "the answer is larger than the relay's payload limit\n"};
  co_return reply;
}

template <class S>
asio::awaitable<void> Relay::Impl::ServeHttp(S& stream,
                                             const http::request<http::string_body>& req) {
  http::response<http::string_body> res{http::status::ok, req.version()};
  res.set(http::field::server, "telemesh");
  res.keep_alive(false);
  const std::string target(req.target());
  const std::string path = target.substr(0, target.find('?'));
  if (req.method() != http::verb::get && req.method() != http::verb::head) {
    res.result(http::status::method_not_allowed);
    res.body() = "GET only\n";
  } else if (path == "/status") {
    res.set(http::field::content_type, "application/json");
    res.set(http::field::cache_control, "no-store");
    res.body() = StatusJson();
  } else if (config.http_handler && !config.http_prefix.empty() &&
             path.rfind(config.http_prefix, 0) == 0) {
    HttpReply reply = co_await CallHttpHandler(target);
    res.result(static_cast<http::status>(reply.status));
    res.set(http::field::content_type, reply.content_type);
    res.set(http::field::cache_control, "no-store");
    res.body() = std::move(reply.body);
  } else {
    fs::path file;
    const http::status st = ResolveStatic(web_root, target, file);
    res.result(st);
    if (st == http::status::ok) {
      std::ifstream in(file, std::ios::binary);
      std::ostringstream text;
      text << in.rdbuf();
      res.body() = text.str();
      res.set(http::field::content_type, ContentType(file));
    } else {
      res.set(http::field::content_type, "text/plain");
      res.body() = st == http::status::forbidden ? "forbidden\n" : "not found\n";
    }
  }
  res.prepare_payload();
  if (req.method() == http::verb::head) res.body().clear();
  error_code ec;
  co_await http::async_write(stream, res, asio::redirect_error(kAwait, ec));
  LowestSocket(stream).shutdown(tcp::socket::shutdown_send, ec);
}

template <class Io>
asio::awaitable<void> Relay::Impl::Writer(std::shared_ptr<Io> io, std::shared_ptr<Peer> peer) {
  bool failed = false;
  for (;;) {
    Queued q;
    bool have = false, closing = false;
    std::optional<asio::ip::udp::endpoint> udp_to;
    {
      std::lock_guard lock(peer->mu);
      if (peer->gone) break;
      have = peer->queue.Pop(q);
      closing = peer->closing;
      udp_to = peer->udp_to;
    }
    if (!have) {
      if (closing) break;
      co_await peer->wake.Wait();
      continue;
    }
    error_code ec;
    if (udp_to && (q.delivery == Delivery::kMesh || q.delivery == Delivery::kAudio)) {
      SendUdp(*q.bytes, *udp_to);  // never blocks: what the socket cannot take is lost
    } else {
      ec = co_await io->Write(*q.bytes);
    }
    if (ec) {
      failed = true;
      break;
    }
    const std::int64_t now = NowNs();
    std::lock_guard lock(peer->mu);
    ++peer->sent_messages;
    peer->sent_bytes += q.bytes->size();
    peer->drain.Add(q.bytes->size(), now);
    if (q.delivery == Delivery::kMesh)
      peer->latency_ms = static_cast<double>(now - ReadCaptureTime(*q.bytes)) * 1e-6;
  }
  if (failed) {
    io->Abort();
    co_return;
  }
  // A graceful end: the peer gets what was written, then a grace period to read it and close
  // (closing at once with unread bytes would reset the connection and lose the last message).
  asio::steady_timer guard(peer->wake.executor());
  guard.expires_after(kLinger);
  guard.async_wait([io](error_code e) {
    if (!e) io->Abort();
  });
  co_await io->Close();
  bool gone = false;
  {
    std::lock_guard lock(peer->mu);
    gone = peer->gone;
  }
  if (!gone) co_await peer->linger.Wait();  // the reader ends it when the peer has closed
  guard.cancel();
  io->Abort();
}

template <class Io>
asio::awaitable<void> Relay::Impl::RunSession(std::shared_ptr<Io> io, asio::steady_timer& watchdog,
                                              std::string address, std::string url_room,
                                              bool over_limit) {
  auto first = co_await io->Read();
  if (!first) co_return;
  const std::int64_t t1 = NowNs();
  auto peer = std::make_shared<Peer>(io->socket().get_executor(), config.viewer_queue_bytes,
                                     config.viewer_queue_messages);
  peer->address = address;
  peer->connected_ns = t1;
  asio::co_spawn(io->socket().get_executor(), Writer(io, peer), asio::detached);

  // Ends the session: the reader keeps reading (and discarding) until the peer closes or the
  // writer's grace period runs out, so that the peer reads the last message.
  auto finish =
      [&](std::shared_ptr<const std::vector<std::uint8_t>> last) -> asio::awaitable<void> {
    CloseWith(peer, std::move(last));
    co_await io->Discard();
    {
      std::lock_guard lock(peer->mu);
      peer->gone = true;
    }
    peer->wake.NotifyHere();
    peer->linger.NotifyHere();
  };

  Refusal refusal;
  codec::Hello hello;
  if (first->header.type != MessageType::kHello) {
    refusal = {"protocol", "the first message must be a hello"};
  } else if (auto h = codec::ParseHello(first->payload); !h) {
    refusal = {"protocol", h.error().message};
  } else {
    hello = std::move(*h);
  }
  if (refusal.code.empty()) {
    const RoomTokens& tokens = TokensFor(hello.room);
    const bool publisher = hello.role == codec::Role::kPublisher;
    if (!codec::IsValidRoomName(hello.room) || (!url_room.empty() && url_room != hello.room)) {
      refusal = {"room", "not a valid room name, or not the room of the URL"};
    } else if (!TokenMatches(publisher ? tokens.publish : tokens.subscribe, hello.token)) {
      refusal = {"auth", publisher ? "wrong publish token" : "wrong subscribe token"};
    } else if (over_limit) {
      refusal = {"limit", "too many connections from this address"};
    }
  }
  watchdog.cancel();
  std::shared_ptr<Room> room;
  if (refusal.code.empty()) {
    std::lock_guard lock(mu);
    auto it = rooms.find(hello.room);
    if (it == rooms.end()) {
      if (static_cast<int>(rooms.size()) >= config.max_rooms) {
        refusal = {"limit", "too many rooms"};
      } else {
        it = rooms.emplace(hello.room, std::make_shared<Room>()).first;
        it->second->name = hello.room;
      }
    }
    if (refusal.code.empty()) room = it->second;
  }
  if (!refusal.code.empty()) {
    std::lock_guard lock(mu);
    ++rejected;
  }
  if (room && hello.role == codec::Role::kViewer) {
    std::lock_guard lock(room->mu);
    if (static_cast<int>(room->viewers.size()) >= config.max_viewers_per_room)
      refusal = {"limit", "too many viewers in this room"};
  }
  if (!refusal.code.empty()) {
    co_await finish(ErrorMsg(refusal.code, refusal.text));
    co_return;
  }

  peer->id = next_id.fetch_add(1);
  peer->role = hello.role;
  peer->name = hello.name;
  peer->room = hello.room;
  peer->max_kbps = hello.max_kbps;
  const bool publisher = hello.role == codec::Role::kPublisher;
  codec::Welcome welcome{peer->id, hello.client_time_ns, t1, NowNs()};
  (void)Deliver(peer, Queued{JsonMessage(MessageType::kWelcome, welcome), 0, Delivery::kAlways},
                false);
  if (udp && !publisher) {
    std::uint32_t key = 0;
    if (RAND_bytes(reinterpret_cast<unsigned char*>(&key), sizeof key) == 1) {
      {
        std::lock_guard lock(peer->mu);
        peer->udp_key = key;
      }
      {
        std::lock_guard lock(mu);
        udp_viewers[peer->id] = peer;
      }
      (void)Deliver(peer,
                    Queued{JsonMessage(MessageType::kStats, MakeUdpOffer(key, config.udp_port)), 0,
                           Delivery::kAlways},
                    false);
    }
  }
  {
    std::lock_guard lock(room->mu);
    if (publisher) {
      Sender& s = room->senders[peer->id];
      s.peer = peer;
      // The hello's sample has no round trip (the relay never learns t3): it serves until the
      // first stats sample.
      s.offset_ns = t1 - hello.client_time_ns;
      OpenRecording(s, room->name);
    } else {
      room->viewers.push_back(peer);
      // Everything the viewer needs to decode what follows.
      for (auto& [sid, s] : room->senders) {
        bool map = false;
        for (auto& [id, st] : s.streams) {
          (void)Deliver(peer, Queued{st.info_message, StreamKey(sid, id), Delivery::kAlways},
                        false);
          if (st.info.kind == "mesh") {
            std::lock_guard plock(peer->mu);
            peer->queue.WaitForKeyframe(StreamKey(sid, id));
          }
          map = map || st.info.kind == "map";
        }
        // A map's sender answers "keyframe" with a snapshot, which only this viewer takes.
        if (map) {
          (void)Deliver(s.peer,
                        Queued{JsonMessage(MessageType::kControl, codec::Control{"keyframe", 0, 0}),
                               0, Delivery::kAlways},
                        false);
        }
      }
    }
  }

  std::shared_ptr<const std::vector<std::uint8_t>> last;
  for (;;) {
    auto in = co_await io->Read();
    if (!in) {
      if (in.error().code != ErrorCode::kIo) last = ErrorMsg("protocol", in.error().message);
      break;
    }
    const std::int64_t now = NowNs();
    codec::MessageHeader h = in->header;
    if (h.type == MessageType::kBye) break;
    if (h.type == MessageType::kHello || h.type == MessageType::kWelcome ||
        h.type == MessageType::kError) {
      last = ErrorMsg("protocol", "unexpected " + std::string(codec::MessageTypeName(h.type)));
      break;
    }
    if (h.type == MessageType::kStats) {
      auto stats = codec::ParseStats(in->payload);
      if (!stats) {
        last = ErrorMsg("protocol", stats.error().message);
        break;
      }
      std::lock_guard lock(room->mu);
      auto sit = room->senders.find(peer->id);
      // The client's clock sample (docs/relay.md, "Clocks"): A = our stats' send time, echoed;
      // B = when the client got it; C = when it sent this; D = now.
      std::int64_t offset = 0, rtt = kUnknownRtt;
      if (stats->relay_send_ns != 0 && stats->echo_client_time_ns != 0) {
        const std::int64_t a = stats->relay_send_ns, b = stats->echo_client_time_ns,
                           c = stats->client_time_ns, d = now;
        offset = ((a - b) + (d - c)) / 2;
        rtt = (d - a) - (c - b);
      }
      if (sit != room->senders.end()) {
        Sender& s = sit->second;
        if (rtt >= 0 && rtt < s.offset_rtt_ns) {
          s.offset_ns = offset;
          s.offset_rtt_ns = rtt;
        }
        s.last_stats_client_ns = stats->client_time_ns;
        s.last_stats_relay_ns = now;
        SendPublisherStats(*room, s, NowNs());
      } else {
        codec::Stats reply;
        reply.echo_client_time_ns = stats->client_time_ns;
        reply.relay_receive_ns = now;
        reply.relay_send_ns = NowNs();
        (void)Deliver(peer, Queued{JsonMessage(MessageType::kStats, reply), 0, Delivery::kAlways},
                      false);
      }
      continue;
    }
    if (h.type == MessageType::kControl) {
      auto control = codec::ParseControl(in->payload);
      if (!control) {
        last = ErrorMsg("protocol", control.error().message);
        break;
      }
      if (control->action == "tier") {
        std::lock_guard lock(peer->mu);
        peer->asked_tier = control->tier;
      } else if (control->action == "auto") {
        std::lock_guard lock(peer->mu);
        peer->asked_tier.reset();  // back to the best tier the link holds, as for a new viewer
        peer->tier_restart = true;
      } else if (control->action == "bitrate") {
        std::lock_guard lock(peer->mu);
        peer->max_kbps = control->max_kbps;
      } else if (control->action == "keyframe" || control->action == "pause" ||
                 control->action == "resume") {
        std::lock_guard lock(room->mu);
        auto msg = JsonMessage(MessageType::kControl, *control);
        for (auto& [sid, s] : room->senders)
          (void)Deliver(s.peer, Queued{msg, 0, Delivery::kAlways}, false);
      }
      continue;
    }
    // Content: StreamInfo, mesh frames, audio, map updates. Publishers only, under their own id.
    if (!publisher) {
      last = ErrorMsg("protocol",
                      "a viewer cannot send " + std::string(codec::MessageTypeName(h.type)));
      break;
    }
    if (h.sender_id != peer->id) {
      last = ErrorMsg("auth", "sender_id " + std::to_string(h.sender_id) +
                                  " is not this client's (" + std::to_string(peer->id) + ")");
      break;
    }
    std::optional<codec::StreamInfo> info;
    if (h.type == MessageType::kStreamInfo) {
      auto parsed = codec::ParseStreamInfo(in->payload);
      if (!parsed) {
        last = ErrorMsg("protocol", parsed.error().message);
        break;
      }
      info = std::move(*parsed);
    }
    std::lock_guard lock(room->mu);
    Sender& s = room->senders[peer->id];
    // Onto the relay clock, once, before fan-out: every viewer shares these bytes.
    if (h.type != MessageType::kStreamInfo) h.capture_time_ns += s.offset_ns;
    std::vector<std::uint8_t> bytes;
    bytes.reserve(codec::MessageSize(in->payload.size()));
    codec::AppendMessage(h, in->payload, bytes);
    auto msg = Share(std::move(bytes));
    Record(s, *msg);
    const std::uint64_t key = StreamKey(peer->id, h.stream_id);
    if (info) {
      StreamState& st = s.streams[h.stream_id];
      st.info = *info;
      st.info_message = msg;
      s.mesh_tiers.clear();
      for (auto& [id, other] : s.streams)
        if (other.info.kind == "mesh") s.mesh_tiers.push_back(other.info.tier);
      std::sort(s.mesh_tiers.begin(), s.mesh_tiers.end());
      s.mesh_tiers.erase(std::unique(s.mesh_tiers.begin(), s.mesh_tiers.end()), s.mesh_tiers.end());
    }
    auto st = s.streams.find(h.stream_id);
    if (st != s.streams.end()) {
      st->second.rate.Add(msg->size(), now);
      ++st->second.messages;
    }
    if (h.type == MessageType::kMeshFrame) {
      ++s.mesh_frames;
      if (st != s.streams.end()) st->second.last_frame = s.mesh_frames;
    }
    const Delivery delivery = DeliveryOf(h.type);
    const bool keyframe = (h.flags & codec::kFlagKeyframe) != 0;
    const bool tiered = delivery == Delivery::kMesh && st != s.streams.end();
    const bool map_stream =
        h.type == MessageType::kMapUpdate && st != s.streams.end() && st->second.info.kind == "map";
    // The tiers this sender is encoding now (all it advertised before its first frames).
    std::vector<std::uint32_t> active;
    if (tiered && s.mesh_frames > kActiveTierFrames) {
      for (const auto& [id, other] : s.streams) {
        if (other.info.kind == "mesh" && other.last_frame + kActiveTierFrames > s.mesh_frames) {
          active.push_back(other.info.tier);
        }
      }
      std::sort(active.begin(), active.end());
    }
    if (active.empty()) active = s.mesh_tiers;
    for (const auto& v : room->viewers) {
      if (tiered) {
        std::uint32_t viewer_tier;
        {
          std::lock_guard plock(v->mu);
          viewer_tier = v->tier;
        }
        if (EffectiveTier(viewer_tier, active) != st->second.info.tier) continue;
      }
      if (map_stream && !TakesMapUpdate(*v, key, h.flags)) continue;
      if (Deliver(v, Queued{msg, key, delivery}, keyframe) == EnqueueResult::kBehind) {
        CloseWith(v, ErrorMsg("behind",
                              "the map updates outran this connection; reconnect for a "
                              "fresh snapshot"));
      }
    }
  }

  // Unregister, then close.
  {
    std::lock_guard lock(room->mu);
    if (publisher) {
      auto it = room->senders.find(peer->id);
      if (it != room->senders.end()) {
        if (it->second.record) std::fclose(it->second.record);
        room->senders.erase(it);
      }
    } else {
      std::erase(room->viewers, peer);
    }
  }
  if (udp && !publisher) {
    std::lock_guard lock(mu);
    udp_viewers.erase(peer->id);
  }
  co_await finish(std::move(last));
  {
    std::lock_guard lock(mu);
    std::lock_guard rlock(room->mu);
    if (room->senders.empty() && room->viewers.empty()) {
      auto it = rooms.find(room->name);
      if (it != rooms.end() && it->second == room) rooms.erase(it);
    }
  }
}

void Relay::Impl::OpenRecording(Sender& s, const std::string& room) const {
  if (config.record_dir.empty()) return;
  std::error_code ec;
  const fs::path dir = fs::path(config.record_dir) / room;
  fs::create_directories(dir, ec);
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &tm);
  s.record_path =
      (dir / (std::string(stamp) + "-" + std::to_string(s.peer->id) + ".tmrec")).string();
  s.record = std::fopen(s.record_path.c_str(), "ab");
}

void Relay::Impl::Record(Sender& s, const std::vector<std::uint8_t>& bytes) const {
  if (!s.record) return;
  if (std::fwrite(bytes.data(), 1, bytes.size(), s.record) != bytes.size()) {
    std::fclose(s.record);  // disk full: stop recording this sender rather than write a torn file
    s.record = nullptr;
  }
}

void Relay::Impl::SendPublisherStats(Room& room, Sender& s, std::int64_t now) const {
  codec::Stats stats;
  stats.echo_client_time_ns = s.last_stats_client_ns;
  stats.relay_receive_ns = s.last_stats_relay_ns;
  stats.relay_send_ns = now;
  stats.viewers = static_cast<std::uint32_t>(room.viewers.size());
  std::uint32_t wanted = std::numeric_limits<std::uint32_t>::max();
  for (const auto& v : room.viewers) {
    std::lock_guard lock(v->mu);
    // The longest viewer queue: a map's sender sends its deltas less often while it grows.
    stats.queued = std::max(stats.queued, static_cast<std::uint32_t>(v->queue.size()));
    // The tier the viewer would take, not the one it gets now: a sender that sends only its
    // smallest tier must still hear that viewers want better, or it would never send better.
    wanted = std::min(wanted, v->tier);
  }
  stats.wanted_tier = room.viewers.empty() ? 0 : wanted;
  double kbps = 0;
  for (auto& [id, st] : s.streams) {
    st.rate.Roll(now);
    kbps += st.rate.kbps;
  }
  stats.kbps = kbps;
  (void)Deliver(s.peer, Queued{JsonMessage(MessageType::kStats, stats), 0, Delivery::kAlways},
                false);
}

void Relay::Impl::DecideTiers(Room& room, std::int64_t now) const {
  std::uint32_t max_tier = 0;
  std::map<std::uint32_t, double> tier_kbps;  // every sender's mesh streams of each tier
  for (auto& [sid, s] : room.senders) {
    if (!s.mesh_tiers.empty()) max_tier = std::max(max_tier, s.mesh_tiers.back());
    for (auto& [id, st] : s.streams) {
      st.rate.Roll(now);
      if (st.info.kind == "mesh") tier_kbps[st.info.tier] += st.rate.kbps;
    }
  }
  const std::int64_t quiet_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(config.tier_up_after).count();
  for (const auto& v : room.viewers) {
    std::lock_guard lock(v->mu);
    const std::uint32_t before = v->tier;
    std::uint32_t tier = v->tier;
    const std::uint64_t drops = v->queue.dropped_frames();
    if (drops > v->drops_seen) v->last_drop_ns = now;
    if (v->asked_tier) {
      tier = std::min(*v->asked_tier, max_tier);
    } else if (v->tier_restart) {
      tier = 0;  // as a new viewer: the best tier, stepping down when frames drop
      v->tier_restart = false;
    } else if (drops > v->drops_seen) {
      tier = std::min(tier + 1, max_tier);  // the link does not hold this tier: step down
    } else if (tier > 0 && now - v->last_drop_ns > quiet_ns &&
               now - v->last_tier_change_ns > quiet_ns) {
      --tier;  // a quiet period: try the better tier again
    }
    // A bitrate cap (hello or Control "bitrate") keeps the viewer on a tier that fits it.
    while (v->max_kbps > 0 && tier < max_tier && tier_kbps[tier] > v->max_kbps) ++tier;
    v->drops_seen = drops;
    if (tier != before) {
      v->tier = tier;
      v->last_tier_change_ns = now;
      for (auto& [sid, s] : room.senders)
        for (auto& [id, st] : s.streams)
          if (st.info.kind == "mesh") v->queue.WaitForKeyframe(StreamKey(sid, id));
    }
  }
}

asio::awaitable<void> Relay::Impl::Tick() {
  for (;;) {
    ticker->expires_after(config.stats_interval);
    error_code ec;
    co_await ticker->async_wait(asio::redirect_error(kAwait, ec));
    if (ec || stop_requested) co_return;
    const std::int64_t now = NowNs();
    if (config.duration.count() > 0 &&
        now - start_ns >=
            std::chrono::duration_cast<std::chrono::nanoseconds>(config.duration).count()) {
      RequestStop();
      co_return;
    }
    std::vector<std::shared_ptr<Room>> list;
    {
      std::lock_guard lock(mu);
      for (auto& [name, r] : rooms) list.push_back(r);
    }
    for (auto& r : list) {
      std::lock_guard lock(r->mu);
      DecideTiers(*r, now);
      bool keyframe_wanted = false;
      for (const auto& v : r->viewers) {
        std::lock_guard plock(v->mu);
        keyframe_wanted |= v->last_tier_change_ns == now;
      }
      for (auto& [sid, s] : r->senders) {
        SendPublisherStats(*r, s, now);
        if (keyframe_wanted) {
          (void)Deliver(s.peer,
                        Queued{JsonMessage(MessageType::kControl, codec::Control{"keyframe", 0, 0}),
                               0, Delivery::kAlways},
                        false);
        }
        if (s.record) std::fflush(s.record);
      }
    }
  }
}

std::string Relay::Impl::StatusJson() const {
  using nlohmann::json;
  const std::int64_t now = NowNs();
  json rooms_json = json::array();
  std::vector<std::shared_ptr<Room>> list;
  json doc;
  {
    std::lock_guard lock(mu);
    for (auto& [name, r] : rooms) list.push_back(r);
    int connections = 0;
    for (auto& [a, n] : per_address) connections += n;
    doc["connections"] = connections;
    doc["connections_total"] = connections_total;
    doc["rejected"] = rejected;
  }
  for (auto& r : list) {
    std::lock_guard lock(r->mu);
    json senders = json::array();
    for (auto& [sid, s] : r->senders) {
      json streams = json::array();
      double kbps = 0;
      for (auto& [id, st] : s.streams) {
        st.rate.Roll(now);
        kbps += st.rate.kbps;
        streams.push_back({{"stream_id", id},
                           {"kind", st.info.kind},
                           {"tier", st.info.tier},
                           {"geometry", st.info.geometry},
                           {"messages", st.messages},
                           {"kbps", st.rate.kbps}});
      }
      senders.push_back({{"id", sid},
                         {"name", s.peer->name},
                         {"address", s.peer->address},
                         {"streams", streams},
                         {"kbps", kbps},
                         {"clock_offset_ns", s.offset_ns},
                         {"clock_rtt_ns", s.offset_rtt_ns == kUnknownRtt ? -1 : s.offset_rtt_ns},
                         {"recording", s.record_path}});
    }
    json viewers = json::array();
    for (const auto& v : r->viewers) {
      std::lock_guard plock(v->mu);
      v->drain.Roll(now);
      viewers.push_back({{"id", v->id},
                         {"name", v->name},
                         {"address", v->address},
                         {"tier", v->tier},
                         {"queued_messages", v->queue.size()},
                         {"queued_bytes", v->queue.bytes()},
                         {"dropped_frames", v->queue.dropped_frames()},
                         {"dropped_audio", v->queue.dropped_audio()},
                         {"sent_messages", v->sent_messages},
                         {"sent_bytes", v->sent_bytes},
                         {"kbps", v->drain.kbps},
                         {"latency_ms", v->latency_ms},
                         {"udp", v->udp_to.has_value()},
                         {"connected_s", static_cast<double>(now - v->connected_ns) * 1e-9}});
    }
    rooms_json.push_back({{"name", r->name}, {"senders", senders}, {"viewers", viewers}});
  }
  doc["rooms"] = rooms_json;
  doc["uptime_s"] = static_cast<double>(now - start_ns) * 1e-9;
  doc["port"] = port;
  doc["tls"] = ssl.has_value();
  return doc.dump();
}

Status LoadTokenFile(const std::string& path, RelayConfig& config) {
  std::ifstream in(path);
  if (!in) return MakeError(ErrorCode::kNotFound, path + ": cannot open the token file");
  nlohmann::json doc = nlohmann::json::parse(in, nullptr, false);
  if (doc.is_discarded() || !doc.is_object())
    return MakeError(ErrorCode::kCorrupt, path + ": not a JSON object");
  auto read = [&](const nlohmann::json& j, const std::string& where, RoomTokens& out) -> Status {
    if (!j.is_object())
      return MakeError(ErrorCode::kCorrupt, path + ": " + where + ": not an object");
    for (const char* key : {"publish", "subscribe"}) {
      if (!j.contains(key)) continue;
      if (!j[key].is_string() || j[key].get<std::string>().size() > codec::kMaxTokenLength)
        return MakeError(ErrorCode::kCorrupt,
                         path + ": " + where + "." + key + ": not a string of at most 256 bytes");
      (std::string_view(key) == "publish" ? out.publish : out.subscribe) =
          j[key].get<std::string>();
    }
    return {};
  };
  if (doc.contains("default"))
    TELEMESH_RETURN_IF_ERROR(read(doc["default"], "default", config.default_tokens));
  if (doc.contains("rooms")) {
    if (!doc["rooms"].is_object())
      return MakeError(ErrorCode::kCorrupt, path + ": rooms: not an object");
    for (auto& [room, j] : doc["rooms"].items()) {
      if (!codec::IsValidRoomName(room))
        return MakeError(ErrorCode::kCorrupt,
                         path + ": rooms: \"" + room + "\" is not a valid room name");
      RoomTokens t = config.default_tokens;
      TELEMESH_RETURN_IF_ERROR(read(j, "rooms." + room, t));
      config.room_tokens[room] = t;
    }
  }
  return {};
}

asio::awaitable<void> Relay::Impl::ReceiveUdp() {
  std::array<std::uint8_t, 2048> buffer{};
  asio::ip::udp::endpoint from;
  for (;;) {
    error_code ec;
    const std::size_t n = co_await udp->async_receive_from(asio::buffer(buffer), from,
                                                           asio::redirect_error(kAwait, ec));
    if (ec) {
      if (!udp->is_open()) co_return;
      continue;
    }
    const auto sub = ParseUdpSubscription(std::span<const std::uint8_t>(buffer.data(), n));
    if (!sub) continue;
    std::shared_ptr<Peer> peer;
    {
      std::lock_guard lock(mu);
      auto it = udp_viewers.find(sub->client_id);
      if (it != udp_viewers.end()) peer = it->second.lock();
    }
    if (!peer) continue;
    {
      std::lock_guard lock(peer->mu);
      // Constant time, like the tokens: a wrong key gets nothing, and no hint how wrong it was.
      if (CRYPTO_memcmp(&peer->udp_key, &sub->key, sizeof sub->key) != 0) continue;
      peer->udp_to = from;
    }
    // The subscription echoed back: the viewer knows its live messages now come this way.
    std::lock_guard lock(udp_mu);
    udp->send_to(asio::buffer(buffer.data(), n), from, 0, ec);
  }
}

void Relay::Impl::SendUdp(const std::vector<std::uint8_t>& message,
                          const asio::ip::udp::endpoint& to) {
  auto count = codec::FragmentCount(message.size(), codec::kDefaultMtu);
  if (!count) return;
  const std::uint32_t id = udp_message_id.fetch_add(1);
  // Synchronous sends on the non-blocking socket, one writer at a time: a full send buffer costs
  // the rest of this message (the viewer's reassembler drops it), never a wait. ReceiveUdp's one
  // pending receive is the socket's only asynchronous operation.
  std::lock_guard lock(udp_mu);
  for (std::size_t i = 0; i < *count; ++i) {
    const std::size_t n = codec::WriteFragment(message, id, i, *count, udp_datagram);
    error_code ec;
    udp->send_to(asio::buffer(udp_datagram.data(), n), to, 0, ec);
    if (ec) return;  // the socket's buffer is full (or the viewer's address is gone): lost
  }
}

Relay::Relay(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Relay::~Relay() { Stop(); }

Expected<std::unique_ptr<Relay>> Relay::Start(const RelayConfig& config) {
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  impl->context.emplace(std::max(1, config.threads));
  if (config.threads < 1 || config.threads > 64)
    return MakeError(ErrorCode::kInvalidArgument, "relay: threads must be 1-64");
  if (!config.web_root.empty()) {
    std::error_code ec;
    impl->web_root = fs::canonical(config.web_root, ec);
    if (ec || !fs::is_directory(impl->web_root))
      return MakeError(ErrorCode::kNotFound, config.web_root + ": the web root is not a folder");
  }
  if (config.tls_cert.empty() != config.tls_key.empty())
    return MakeError(ErrorCode::kInvalidArgument, "relay: TLS needs both a certificate and a key");
  if (!config.tls_cert.empty()) {
    error_code ec;
    impl->ssl.emplace(asio::ssl::context::tls_server);
    impl->ssl->set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                           asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 |
                           asio::ssl::context::no_tlsv1_1);
    impl->ssl->use_certificate_chain_file(config.tls_cert, ec);
    if (ec) return MakeError(ErrorCode::kInvalidArgument, config.tls_cert + ": " + ec.message());
    impl->ssl->use_private_key_file(config.tls_key, asio::ssl::context::pem, ec);
    if (ec) return MakeError(ErrorCode::kInvalidArgument, config.tls_key + ": " + ec.message());
  }
  error_code ec;
  const auto address = asio::ip::make_address(config.bind, ec);
  if (ec)
    return MakeError(ErrorCode::kInvalidArgument,
                     "relay: bind address \"" + config.bind + "\" is not an IP address");
  tcp::endpoint endpoint(address, config.port);
  impl->acceptor.emplace(*impl->context);
  impl->acceptor->open(endpoint.protocol(), ec);
  if (!ec) impl->acceptor->set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor->bind(endpoint, ec);
  if (!ec) impl->acceptor->listen(asio::socket_base::max_listen_connections, ec);
  if (ec)
    return MakeError(ErrorCode::kIo, "relay: cannot listen on " + config.bind + ":" +
                                         std::to_string(config.port) + ": " + ec.message());
  impl->port = impl->acceptor->local_endpoint().port();
  if (config.udp_port != 0) {
    const asio::ip::udp::endpoint udp_endpoint(address, config.udp_port);
    impl->udp.emplace(*impl->context);
    impl->udp->open(udp_endpoint.protocol(), ec);
    if (!ec) impl->udp->bind(udp_endpoint, ec);
    if (!ec) impl->udp->non_blocking(true, ec);
    if (ec)
      return MakeError(ErrorCode::kIo, "relay: cannot bind UDP " + config.bind + ":" +
                                           std::to_string(config.udp_port) + ": " + ec.message());
    // Room for a few large frames in flight; the kernel caps it at net.core.wmem_max.
    impl->udp->set_option(asio::socket_base::send_buffer_size(4 << 20), ec);
    impl->udp_datagram.resize(codec::kDefaultMtu);
  }
  if (config.http_handler) impl->http_pool.emplace(1);
  impl->start_ns = NowNs();
  impl->ticker.emplace(*impl->context);
  Impl* self = impl.get();
  asio::co_spawn(*impl->context, self->Accept(), asio::detached);
  asio::co_spawn(*impl->context, self->Tick(), asio::detached);
  if (impl->udp) asio::co_spawn(*impl->context, self->ReceiveUdp(), asio::detached);
  for (int i = 0; i < config.threads; ++i) {
    impl->threads.emplace_back([self] {
      self->context->run();
      std::lock_guard lock(self->stop_mu);
      self->stopped = true;
      self->stop_cv.notify_all();
    });
  }
  return std::unique_ptr<Relay>(new Relay(std::move(impl)));
}

std::uint16_t Relay::port() const { return impl_->port; }
bool Relay::tls() const { return impl_->ssl.has_value(); }
std::string Relay::Status() const { return impl_->StatusJson(); }

bool Relay::WaitFor(std::chrono::milliseconds timeout) const {
  std::unique_lock lock(impl_->stop_mu);
  return impl_->stop_cv.wait_for(lock, timeout, [&] { return impl_->stopped; });
}

void Relay::Stop() {
  if (!impl_ || !impl_->context) return;
  impl_->RequestStop();
  for (auto& t : impl_->threads)
    if (t.joinable()) t.join();
  impl_->threads.clear();
  // A handler still running finishes (its answer goes nowhere) before the context goes.
  if (impl_->http_pool) {
    impl_->http_pool->stop();
    impl_->http_pool->join();
  }
  {
    std::lock_guard lock(impl_->mu);
    for (auto& [name, room] : impl_->rooms) {
      std::lock_guard rlock(room->mu);
      for (auto& [id, s] : room->senders) {
        if (s.record) std::fclose(s.record);
        s.record = nullptr;
      }
    }
    impl_->rooms.clear();
  }
  // Destroying the io context destroys the suspended sessions (their sockets close).
  impl_->ticker.reset();
  impl_->acceptor.reset();
  impl_->udp.reset();
  impl_->context.reset();
  std::lock_guard lock(impl_->stop_mu);
  impl_->stopped = true;
  impl_->stop_cv.notify_all();
}

}  // namespace telemesh::transport
