// The relay client (docs/relay.md): one io thread per client runs a reader coroutine (welcome,
// clock samples, the receive queue) and a writer coroutine (the bounded send queue, periodic
// clock-sample stats), as the relay does for each of its connections.
#include <openssl/ssl.h>

#include <atomic>
#include <charconv>
#include <condition_variable>
#include <deque>
#include <future>
#include <limits>
#include <mutex>
#include <thread>

#include "telemesh/transport/client.hpp"
#include "telemesh/transport/clock.hpp"
#include "telemesh/transport/internal/asio.hpp"
#include "telemesh/transport/internal/peer.hpp"
#include "telemesh/transport/udp.hpp"

#include <boost/asio/ip/udp.hpp>

#include "telemesh/codec/fragments.hpp"

namespace telemesh::transport {

namespace {

using namespace internal;
using codec::MessageType;

}  // namespace

Expected<RelayUrl> ParseRelayUrl(std::string_view url) {
  RelayUrl u;
  const std::size_t scheme_end = url.find("://");
  // The URL may hold a token: errors name the part that is wrong, never the whole text.
  if (scheme_end == std::string_view::npos)
    return MakeError(ErrorCode::kInvalidArgument,
                     "relay URL: no scheme (tcp://, tls://, ws://, wss://)");
  u.scheme = std::string(url.substr(0, scheme_end));
  if (u.scheme != "tcp" && u.scheme != "tls" && u.scheme != "ws" && u.scheme != "wss")
    return MakeError(ErrorCode::kInvalidArgument,
                     "relay URL: scheme \"" + u.scheme + "\" is not tcp, tls, ws or wss");
  std::string_view rest = url.substr(scheme_end + 3);
  const std::size_t query = rest.find('?');
  std::string_view query_text;
  if (query != std::string_view::npos) {
    query_text = rest.substr(query + 1);
    rest = rest.substr(0, query);
  }
  const std::size_t slash = rest.find('/');
  std::string_view authority = rest.substr(0, slash);
  const std::string_view path = slash == std::string_view::npos ? "" : rest.substr(slash);
  std::string_view port_text;
  if (!authority.empty() && authority[0] == '[') {  // [v6]:port
    const std::size_t close = authority.find(']');
    if (close == std::string_view::npos)
      return MakeError(ErrorCode::kInvalidArgument, "relay URL: unclosed [ in the host");
    u.host = std::string(authority.substr(1, close - 1));
    if (close + 1 < authority.size() && authority[close + 1] == ':')
      port_text = authority.substr(close + 2);
  } else {
    const std::size_t colon = authority.rfind(':');
    u.host = std::string(authority.substr(0, colon));
    if (colon != std::string_view::npos) port_text = authority.substr(colon + 1);
  }
  if (u.host.empty()) return MakeError(ErrorCode::kInvalidArgument, "relay URL: no host");
  if (port_text.empty()) {
    u.port = u.scheme == "wss" ? 443 : u.scheme == "ws" ? 80 : 7480;
  } else {
    unsigned value = 0;
    auto [p, ec] = std::from_chars(port_text.data(), port_text.data() + port_text.size(), value);
    if (ec != std::errc() || p != port_text.data() + port_text.size() || value == 0 ||
        value > 65535)
      return MakeError(ErrorCode::kInvalidArgument,
                       "relay URL: port \"" + std::string(port_text) + "\" is not 1-65535");
    u.port = static_cast<std::uint16_t>(value);
  }
  if (!path.empty()) {
    if (path.rfind("/room/", 0) != 0 || !codec::IsValidRoomName(path.substr(6)))
      return MakeError(ErrorCode::kInvalidArgument,
                       "relay URL: the path must be /room/NAME with a valid room name");
    u.room = std::string(path.substr(6));
  }
  while (!query_text.empty()) {
    const std::size_t amp = query_text.find('&');
    const std::string_view kv = query_text.substr(0, amp);
    if (kv.rfind("token=", 0) == 0) u.token = std::string(kv.substr(6));
    query_text = amp == std::string_view::npos ? "" : query_text.substr(amp + 1);
  }
  return u;
}

struct Client::Impl {
  ClientOptions options;
  asio::io_context context{1};
  std::thread thread;
  std::optional<asio::ssl::context> ssl;
  Event wake{context.get_executor()};  // the writer waits on it
  Event recv_space{
      context.get_executor()};           // the reader waits on it while the receive queue is full
  Event done{context.get_executor()};    // the writer waits on it for the reader to end
  asio::steady_timer deadline{context};  // bounds connect, TLS and hello
  // The socket the deadline closes; it follows the socket into TLS, WebSocket and the Io.
  std::shared_ptr<tcp::socket*> watched = std::make_shared<tcp::socket*>(nullptr);
  std::atomic<std::uint32_t> id{0};
  std::atomic<std::int64_t> offset_ns{0};
  std::atomic<std::int64_t> rtt_ns{std::numeric_limits<std::int64_t>::max()};

  mutable std::mutex mu;  // everything below
  std::condition_variable cv;
  std::deque<std::shared_ptr<const std::vector<std::uint8_t>>> send_queue;
  std::size_t send_bytes = 0;
  bool closing = false;   // Close(): Bye queued, the writer ends after it
  bool finished = false;  // the reader ended
  std::deque<Message> received;
  std::optional<Error> error;  // why the connection ended
  RateMeter send_rate, receive_rate;
  // The relay's last stats: its send time and when we got it (echoed in our stats).
  std::int64_t relay_stats_send_ns = 0;
  std::int64_t relay_stats_received_ns = 0;

  // UDP (docs/relay.md, "UDP"): on the io thread only. Declared after the context: destroyed first.
  std::optional<asio::ip::udp::socket> udp;
  std::atomic<bool> udp_confirmed{false};

  void Push(std::shared_ptr<const std::vector<std::uint8_t>> m) {
    {
      std::lock_guard lock(mu);
      send_bytes += m->size();
      send_queue.push_back(std::move(m));
    }
    asio::post(context, [this] { wake.NotifyHere(); });
  }
  void End(std::optional<Error> why) {
    std::lock_guard lock(mu);
    if (!error) error = why ? *why : Error{ErrorCode::kIo, "the connection is closed"};
    finished = true;
    cv.notify_all();
  }
  // Folds a clock sample in: the one with the smallest round trip wins (NTP's rule).
  void Sample(std::int64_t t0, std::int64_t t1, std::int64_t t2, std::int64_t t3) {
    const std::int64_t rtt = (t3 - t0) - (t2 - t1);
    if (rtt < 0 || rtt >= rtt_ns.load()) return;
    offset_ns = ((t1 - t0) + (t2 - t3)) / 2;
    rtt_ns = rtt;
  }

  asio::awaitable<void> Run(RelayUrl url, codec::Hello hello, std::promise<Status>& ready,
                            std::int64_t deadline_ns);
  template <class S>
  asio::awaitable<void> Start(S stream, const RelayUrl& url, codec::Hello hello,
                              std::promise<Status>& ready);
  template <class Io>
  asio::awaitable<void> Session(std::shared_ptr<Io> io, codec::Hello hello,
                                std::promise<Status>& ready);
  template <class Io>
  asio::awaitable<void> Writer(std::shared_ptr<Io> io);
  void StartUdp(const asio::ip::address& relay, const UdpOffer& offer);
  asio::awaitable<void> UdpSubscribe(UdpSubscription subscription);
  asio::awaitable<void> UdpReader(std::uint32_t key);
};

void Client::Impl::StartUdp(const asio::ip::address& relay, const UdpOffer& offer) {
  error_code ec;
  const asio::ip::udp::endpoint to(relay, offer.port);
  udp.emplace(context);
  udp->open(to.protocol(), ec);
  // A whole large frame's fragments may arrive before the reader runs (capped by rmem_max).
  if (!ec) udp->set_option(asio::socket_base::receive_buffer_size(4 << 20), ec);
  if (!ec) udp->connect(to, ec);  // datagrams from the relay's port only
  if (ec) {
    udp.reset();  // stay on TCP/WS
    return;
  }
  asio::co_spawn(context, UdpSubscribe(UdpSubscription{id, offer.key}), asio::detached);
  asio::co_spawn(context, UdpReader(offer.key), asio::detached);
}

asio::awaitable<void> Client::Impl::UdpSubscribe(UdpSubscription subscription) {
  // The subscription is a datagram too: repeated until the relay echoes it.
  const auto datagram = WriteUdpSubscription(subscription);
  asio::steady_timer timer(context);
  for (int attempt = 0; attempt < 10 && udp && !udp_confirmed; ++attempt) {
    error_code ec;
    co_await udp->async_send(asio::buffer(datagram), asio::redirect_error(kAwait, ec));
    if (ec) co_return;
    timer.expires_after(std::chrono::milliseconds(100));
    co_await timer.async_wait(asio::redirect_error(kAwait, ec));
  }
}

asio::awaitable<void> Client::Impl::UdpReader(std::uint32_t key) {
  codec::ReassemblyConfig config;
  config.limits = options.limits;
  codec::Reassembler reassembler(config);
  std::vector<std::uint8_t> buffer(codec::kMaxDatagram), bytes;
  int datagrams = 0;
  for (;;) {
    error_code ec;
    const std::size_t n =
        co_await udp->async_receive(asio::buffer(buffer), asio::redirect_error(kAwait, ec));
    if (ec) {
      if (ec == asio::error::operation_aborted || !udp->is_open()) co_return;
      continue;  // e.g. ICMP port unreachable before the relay subscribed us
    }
    const std::span<const std::uint8_t> datagram(buffer.data(), n);
    if (const auto echo = ParseUdpSubscription(datagram)) {
      if (echo->client_id == id && echo->key == key) udp_confirmed = true;
      continue;
    }
    if (datagrams++ == options.udp_drop_datagram) continue;
    const std::int64_t now = NowNs();
    auto complete = reassembler.Add(datagram, now, bytes);
    if (!complete || !*complete) continue;  // refused fragments and messages are only lost frames
    auto header = codec::ParseHeader(bytes, options.limits);
    if (!header) continue;
    Message m;
    m.header = *header;
    m.bytes = bytes;
    std::lock_guard lock(mu);
    // Live messages never wait: with the receive queue full, this one is lost.
    if (closing || received.size() >= options.receive_queue_messages) continue;
    receive_rate.Add(m.bytes.size(), now);
    received.push_back(std::move(m));
    cv.notify_all();
  }
}

asio::awaitable<void> Client::Impl::Run(RelayUrl url, codec::Hello hello,
                                        std::promise<Status>& ready, std::int64_t deadline_ns) {
  error_code ec;
  tcp::resolver resolver(context);
  auto endpoints = co_await resolver.async_resolve(url.host, std::to_string(url.port),
                                                   asio::redirect_error(kAwait, ec));
  if (ec) {
    ready.set_value(MakeError(ErrorCode::kIo, "cannot resolve " + url.host + ": " + ec.message()));
    co_return;
  }
  tcp::socket socket(context);
  // Connect, TLS and hello must fit the caller's timeout: the deadline closes the socket.
  *watched = &socket;
  deadline.expires_after(
      std::chrono::nanoseconds(std::max<std::int64_t>(0, deadline_ns - NowNs())));
  deadline.async_wait([watched = watched](error_code e) {
    if (e || !*watched) return;
    error_code ignored;
    (*watched)->close(ignored);
  });
  error_code last_ec = asio::error::host_not_found;
  for (const auto& entry : endpoints) {
    socket.close(ec);
    socket.open(entry.endpoint().protocol(), ec);
    if (options.receive_buffer_bytes > 0)
      socket.set_option(asio::socket_base::receive_buffer_size(options.receive_buffer_bytes), ec);
    co_await socket.async_connect(entry.endpoint(), asio::redirect_error(kAwait, last_ec));
    if (!last_ec) break;
  }
  if (last_ec) {
    ready.set_value(MakeError(ErrorCode::kIo, "cannot connect to " + url.host + ":" +
                                                  std::to_string(url.port) + ": " +
                                                  last_ec.message()));
    co_return;
  }
  socket.set_option(tcp::no_delay(true), ec);
  if (url.scheme == "tls" || url.scheme == "wss") {
    ssl.emplace(asio::ssl::context::tls_client);
    ssl->set_verify_mode(asio::ssl::verify_peer);
    if (!options.ca_file.empty()) {
      ssl->load_verify_file(options.ca_file, ec);
      if (ec) {
        ready.set_value(
            MakeError(ErrorCode::kInvalidArgument, options.ca_file + ": " + ec.message()));
        co_return;
      }
    } else {
      ssl->set_default_verify_paths(ec);
    }
    SslStream tls(std::move(socket), *ssl);
    *watched = &tls.next_layer();
    tls.set_verify_callback(asio::ssl::host_name_verification(url.host));
    SSL_set_tlsext_host_name(tls.native_handle(), url.host.c_str());
    co_await tls.async_handshake(asio::ssl::stream_base::client, asio::redirect_error(kAwait, ec));
    if (ec) {
      ready.set_value(MakeError(ErrorCode::kIo, "TLS with " + url.host + ": " + ec.message()));
      co_return;
    }
    co_await Start(std::move(tls), url, std::move(hello), ready);
  } else {
    co_await Start(std::move(socket), url, std::move(hello), ready);
  }
  *watched = nullptr;
}

template <class S>
asio::awaitable<void> Client::Impl::Start(S stream, const RelayUrl& url, codec::Hello hello,
                                          std::promise<Status>& ready) {
  *watched = &LowestSocket(stream);
  if (url.scheme == "ws" || url.scheme == "wss") {
    websocket::stream<S> ws(std::move(stream));
    *watched = &beast::get_lowest_layer(ws);
    error_code ec;
    co_await ws.async_handshake(url.host + ":" + std::to_string(url.port), "/room/" + hello.room,
                                asio::redirect_error(kAwait, ec));
    if (ec) {
      ready.set_value(
          MakeError(ErrorCode::kIo, "WebSocket with " + url.host + ": " + ec.message()));
      co_return;
    }
    co_await Session(std::make_shared<WsIo<S>>(std::move(ws), options.limits), std::move(hello),
                     ready);
  } else {
    co_await Session(std::make_shared<RawIo<S>>(std::move(stream), options.limits),
                     std::move(hello), ready);
  }
}

template <class Io>
asio::awaitable<void> Client::Impl::Session(std::shared_ptr<Io> io, codec::Hello hello,
                                            std::promise<Status>& ready) {
  *watched = &io->socket();
  hello.client_time_ns = NowNs();
  error_code ec = co_await io->Write(codec::MakeJsonMessage(MessageType::kHello, hello));
  if (ec) {
    ready.set_value(MakeError(ErrorCode::kIo, "sending the hello: " + ec.message()));
    co_return;
  }
  auto first = co_await io->Read();
  const std::int64_t t3 = NowNs();
  if (!first) {
    ready.set_value(Unexpected(std::move(first).error()));
    co_return;
  }
  if (first->header.type == MessageType::kError) {
    auto e = codec::ParseErrorMessage(first->payload);
    ready.set_value(e ? MakeError(ErrorCode::kInvalidArgument, e->code + ": " + e->message)
                      : Unexpected(std::move(e).error()));
    co_return;
  }
  auto welcome = first->header.type == MessageType::kWelcome
                     ? codec::ParseWelcome(first->payload)
                     : Expected<codec::Welcome>(MakeError(
                           ErrorCode::kCorrupt, "the relay's first message is not a welcome"));
  if (!welcome) {
    ready.set_value(Unexpected(std::move(welcome).error()));
    co_return;
  }
  id = welcome->client_id;
  Sample(welcome->client_time_ns, welcome->relay_receive_ns, welcome->relay_send_ns, t3);
  deadline.cancel();
  *watched = nullptr;
  ready.set_value(Status{});  // `ready` dies with Connect's frame after this: no more use of it

  asio::co_spawn(io->socket().get_executor(), Writer(io), asio::detached);
  std::optional<Error> why;
  for (;;) {
    auto in = co_await io->Read();
    const std::int64_t now = NowNs();
    if (!in) {
      why = std::move(in).error();
      break;
    }
    const codec::MessageHeader& h = in->header;
    if (h.type == MessageType::kError) {
      auto e = codec::ParseErrorMessage(in->payload);
      why = e ? Error{ErrorCode::kInvalidArgument, e->code + ": " + e->message} : e.error();
      break;
    }
    if (h.type == MessageType::kBye) {
      auto b = codec::ParseBye(in->payload);
      why = Error{ErrorCode::kIo, "the relay closed the connection: " + (b ? b->reason : "bye")};
      break;
    }
    if (h.type == MessageType::kStats) {
      auto s = codec::ParseStats(in->payload);
      if (s && options.udp && !udp) {
        if (const auto offer = AsUdpOffer(*s)) {
          error_code ignored;
          StartUdp(io->socket().remote_endpoint(ignored).address(), *offer);
          continue;
        }
      }
      if (s) {
        if (s->echo_client_time_ns != 0)
          Sample(s->echo_client_time_ns, s->relay_receive_ns, s->relay_send_ns, now);
        std::lock_guard lock(mu);
        relay_stats_send_ns = s->relay_send_ns;
        relay_stats_received_ns = now;
      }
    }
    Message m;
    m.header = h;
    codec::AppendMessage(h, in->payload, m.bytes);
    for (;;) {
      {
        std::lock_guard lock(mu);
        if (closing || received.size() < options.receive_queue_messages) break;
      }
      co_await recv_space.Wait();
    }
    std::lock_guard lock(mu);
    receive_rate.Add(m.bytes.size(), now);
    received.push_back(std::move(m));
    cv.notify_all();
  }
  End(why);
  wake.NotifyHere();
  done.NotifyHere();
  io->Abort();
}

template <class Io>
asio::awaitable<void> Client::Impl::Writer(std::shared_ptr<Io> io) {
  asio::steady_timer stats_timer(io->socket().get_executor());
  const bool stats = options.stats_interval.count() > 0;
  auto arm = [&] {
    if (!stats) return;
    stats_timer.expires_after(options.stats_interval);
    stats_timer.async_wait([this](error_code e) {
      if (e) return;
      codec::Stats s;
      {
        std::lock_guard lock(mu);
        s.relay_send_ns = relay_stats_send_ns;
        s.echo_client_time_ns = relay_stats_received_ns;
        s.queued = static_cast<std::uint32_t>(send_queue.size());
        send_rate.Roll(NowNs());
        s.kbps = send_rate.kbps;
      }
      s.client_time_ns = NowNs();  // as late as possible: the relay's sample uses it
      Push(std::make_shared<const std::vector<std::uint8_t>>(
          codec::MakeJsonMessage(MessageType::kStats, s)));
    });
  };
  arm();
  for (;;) {
    std::shared_ptr<const std::vector<std::uint8_t>> m;
    bool closing_now = false;
    {
      std::lock_guard lock(mu);
      if (finished) break;
      if (!send_queue.empty()) {
        m = std::move(send_queue.front());
        send_queue.pop_front();
        send_bytes -= m->size();
      }
      closing_now = closing;
    }
    if (!m) {
      if (closing_now) {
        // Everything is written, Bye last: end our direction and let the relay close.
        co_await io->Close();
        co_await done.Wait();
        break;
      }
      co_await wake.Wait();
      continue;
    }
    // A stats message is stamped when it is written, not when it was queued.
    const bool is_stats = m->size() >= codec::kHeaderSize &&
                          (*m)[5] == static_cast<std::uint8_t>(MessageType::kStats);
    const error_code ec = co_await io->Write(*m);
    if (ec) {
      io->Abort();
      break;
    }
    std::lock_guard lock(mu);
    send_rate.Add(m->size(), NowNs());
    if (is_stats) arm();
  }
  stats_timer.cancel();
}

Client::Client(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Client::~Client() { Close(); }

Expected<std::unique_ptr<Client>> Client::Connect(std::string_view url_text, codec::Hello hello,
                                                  std::chrono::milliseconds timeout,
                                                  const ClientOptions& options) {
  TELEMESH_ASSIGN_OR_RETURN(RelayUrl url, ParseRelayUrl(url_text));
  if (hello.room.empty()) hello.room = url.room;
  if (hello.room.empty())
    return MakeError(ErrorCode::kInvalidArgument,
                     "relay URL: no room (/room/NAME) and none in the hello");
  if (!url.room.empty() && url.room != hello.room)
    return MakeError(ErrorCode::kInvalidArgument, "relay URL: the room differs from the hello's");
  if (hello.token.empty()) hello.token = url.token;
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  std::promise<Status> ready;
  auto ready_future = ready.get_future();
  Impl* self = impl.get();
  const std::int64_t deadline =
      NowNs() + std::chrono::duration_cast<std::chrono::nanoseconds>(timeout).count();
  asio::co_spawn(impl->context, self->Run(url, std::move(hello), ready, deadline), asio::detached);
  impl->thread = std::thread([self] {
    self->context.run();
    self->End(std::nullopt);
  });
  Status status = ready_future.get();  // the deadline timer bounds the wait
  auto client = std::unique_ptr<Client>(new Client(std::move(impl)));
  if (!status) {
    client->Close();
    return Unexpected(std::move(status).error());
  }
  return client;
}

std::uint32_t Client::client_id() const { return impl_->id; }
std::int64_t Client::clock_offset_ns() const { return impl_->offset_ns; }
std::int64_t Client::round_trip_ns() const { return impl_->rtt_ns; }
bool Client::udp_active() const { return impl_->udp_confirmed; }

bool Client::Send(std::shared_ptr<const std::vector<std::uint8_t>> message) {
  if (!message) return false;
  {
    std::lock_guard lock(impl_->mu);
    if (impl_->closing || impl_->finished) return false;
    if (impl_->send_queue.size() >= impl_->options.send_queue_messages ||
        impl_->send_bytes + message->size() > impl_->options.send_queue_bytes)
      return false;
    impl_->send_bytes += message->size();
    impl_->send_queue.push_back(std::move(message));
  }
  Impl* self = impl_.get();
  asio::post(impl_->context, [self] { self->wake.NotifyHere(); });
  return true;
}

std::size_t Client::queued_bytes() const {
  std::lock_guard lock(impl_->mu);
  return impl_->send_bytes;
}

double Client::send_kbps() const {
  std::lock_guard lock(impl_->mu);
  impl_->send_rate.Roll(NowNs());
  return impl_->send_rate.kbps;
}

double Client::receive_kbps() const {
  std::lock_guard lock(impl_->mu);
  impl_->receive_rate.Roll(NowNs());
  return impl_->receive_rate.kbps;
}

Expected<std::optional<Message>> Client::Receive(std::chrono::milliseconds timeout) {
  std::unique_lock lock(impl_->mu);
  impl_->cv.wait_for(lock, timeout, [&] { return !impl_->received.empty() || impl_->finished; });
  if (impl_->received.empty()) {
    if (impl_->finished) return Unexpected(*impl_->error);
    return std::optional<Message>();
  }
  Message m = std::move(impl_->received.front());
  impl_->received.pop_front();
  lock.unlock();
  Impl* self = impl_.get();
  asio::post(impl_->context, [self] { self->recv_space.NotifyHere(); });
  return std::optional<Message>(std::move(m));
}

void Client::Close(std::string_view reason) {
  if (!impl_ || !impl_->thread.joinable()) return;
  Impl* self = impl_.get();
  bool send_bye = false;
  {
    std::lock_guard lock(self->mu);
    send_bye = !self->closing && !self->finished && self->id != 0;
    self->closing = true;
    if (send_bye) {
      codec::MessageHeader h;
      h.sender_id = self->id;
      auto bye = std::make_shared<const std::vector<std::uint8_t>>(
          codec::MakeJsonMessage(MessageType::kBye, codec::Bye{std::string(reason)}, h));
      self->send_bytes += bye->size();
      self->send_queue.push_back(std::move(bye));
    }
  }
  asio::post(self->context, [self] {
    self->wake.NotifyHere();
    self->recv_space.NotifyHere();
  });
  if (send_bye) {
    // What is queued goes out, then the relay closes; a relay that does not is cut off.
    std::unique_lock lock(self->mu);
    self->cv.wait_for(lock, std::chrono::seconds(2), [&] { return self->finished; });
  }
  self->context.stop();
  self->thread.join();
}

}  // namespace telemesh::transport
