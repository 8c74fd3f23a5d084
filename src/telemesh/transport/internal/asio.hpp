// Asio and Beast for the transport's .cpp files only (relay.cpp, client.cpp): the one place that
// includes them, and the message I/O both ends share. Not a public header.
#pragma once

// <utility> before Asio's awaitable: GCC 12 needs std::exchange declared first.
#include <utility>

// Clang 14 with libstdc++ has <coroutine> but Asio 1.74 looks for <experimental/coroutine> under
// clang; tell it the standard header is there.
#if defined(__clang__) && !defined(BOOST_ASIO_HAS_CO_AWAIT)
#define BOOST_ASIO_HAS_CO_AWAIT 1
#define BOOST_ASIO_HAS_STD_COROUTINE 1
#endif

#include <array>
#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <cstdint>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "telemesh/codec/wire.hpp"
#include "telemesh/core/expected.hpp"

namespace telemesh::transport::internal {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace websocket = boost::beast::websocket;
using tcp = asio::ip::tcp;
using SslStream = asio::ssl::stream<tcp::socket>;
using boost::system::error_code;
constexpr auto kAwait = asio::use_awaitable;

// One received wire message: its header (checked, crc included) and a copy of its payload.
struct Incoming {
  codec::MessageHeader header;
  std::vector<std::uint8_t> payload;
};

inline tcp::socket& LowestSocket(tcp::socket& s) { return s; }
inline tcp::socket& LowestSocket(SslStream& s) { return s.next_layer(); }

// Wire messages back to back on a byte stream S (a socket or a TLS stream).
template <class S>
class RawIo {
 public:
  RawIo(S stream, codec::WireLimits limits) : stream_(std::move(stream)), parser_(limits) {}
  // Bytes read before the connection's kind was known.
  void Preload(std::span<const std::uint8_t> bytes) { parser_.Feed(bytes); }

  // The next message, or the error that ends the connection (closed, corrupt, oversized).
  asio::awaitable<Expected<Incoming>> Read() {
    for (;;) {
      auto next = parser_.Next();
      if (!next) co_return Unexpected(std::move(next).error());
      if (next->ready) {
        const codec::MessageView& m = next->message;
        co_return Incoming{m.header, std::vector<std::uint8_t>(m.payload.begin(), m.payload.end())};
      }
      error_code ec;
      const std::size_t n =
          co_await stream_.async_read_some(asio::buffer(chunk_), asio::redirect_error(kAwait, ec));
      if (ec) co_return MakeError(ErrorCode::kIo, "connection closed: " + ec.message());
      parser_.Feed(std::span<const std::uint8_t>(chunk_.data(), n));
    }
  }
  // Reads and drops bytes until the peer closes (or the socket is closed): the end of a session,
  // so that the peer can read the relay's last message before the connection goes.
  asio::awaitable<void> Discard() {
    error_code ec;
    while (!ec)
      co_await stream_.async_read_some(asio::buffer(chunk_), asio::redirect_error(kAwait, ec));
  }
  asio::awaitable<error_code> Write(const std::vector<std::uint8_t>& bytes) {
    error_code ec;
    co_await asio::async_write(stream_, asio::buffer(bytes), asio::redirect_error(kAwait, ec));
    co_return ec;
  }
  // Ends the sending direction (the peer reads what was written, then end of stream); Abort()
  // closes the socket. TLS too ends at the TCP level: waiting for the peer's close_notify would
  // need a read beside the one the session already has.
  asio::awaitable<void> Close() {
    error_code ec;
    LowestSocket(stream_).shutdown(tcp::socket::shutdown_send, ec);
    co_return;
  }
  void Abort() {
    error_code ec;
    LowestSocket(stream_).close(ec);
  }
  tcp::socket& socket() { return LowestSocket(stream_); }

 private:
  S stream_;
  codec::StreamParser parser_;
  std::array<std::uint8_t, 64 * 1024> chunk_{};
};

// One wire message per binary WebSocket message.
template <class S>
class WsIo {
 public:
  WsIo(websocket::stream<S> ws, codec::WireLimits limits) : ws_(std::move(ws)), limits_(limits) {
    ws_.binary(true);
    ws_.read_message_max(codec::MessageSize(limits.max_payload));
  }
  websocket::stream<S>& ws() { return ws_; }

  asio::awaitable<Expected<Incoming>> Read() {
    error_code ec;
    buffer_.clear();
    co_await ws_.async_read(buffer_, asio::redirect_error(kAwait, ec));
    if (ec) co_return MakeError(ErrorCode::kIo, "connection closed: " + ec.message());
    if (!ws_.got_binary()) co_return MakeError(ErrorCode::kCorrupt, "a text WebSocket message");
    const auto data = buffer_.cdata();
    auto m = codec::ParseMessage(
        std::span<const std::uint8_t>(static_cast<const std::uint8_t*>(data.data()), data.size()),
        limits_);
    if (!m) co_return Unexpected(std::move(m).error());
    co_return Incoming{m->header, std::vector<std::uint8_t>(m->payload.begin(), m->payload.end())};
  }
  asio::awaitable<void> Discard() {
    error_code ec;
    while (!ec) {
      buffer_.clear();
      co_await ws_.async_read(buffer_, asio::redirect_error(kAwait, ec));
    }
  }
  asio::awaitable<error_code> Write(const std::vector<std::uint8_t>& bytes) {
    error_code ec;
    co_await ws_.async_write(asio::buffer(bytes), asio::redirect_error(kAwait, ec));
    co_return ec;
  }
  asio::awaitable<void> Close() {
    error_code ec;
    co_await ws_.async_close(websocket::close_code::normal, asio::redirect_error(kAwait, ec));
  }
  void Abort() {
    error_code ec;
    beast::get_lowest_layer(ws_).close(ec);
  }
  tcp::socket& socket() { return beast::get_lowest_layer(ws_); }

 private:
  websocket::stream<S> ws_;
  codec::WireLimits limits_;
  beast::flat_buffer buffer_;
};

// Wakes a coroutine that waits on an executor: Wait() suspends until Notify() (from any thread)
// or Cancel(). A steady_timer that never expires serves as the event; Notify posts its cancel to
// the waiter's executor so a notify between the waiter's check and its wait is not lost.
class Event {
 public:
  explicit Event(const asio::any_io_executor& ex) : timer_(ex) {}
  asio::awaitable<void> Wait() {
    timer_.expires_at(asio::steady_timer::time_point::max());
    error_code ec;
    co_await timer_.async_wait(asio::redirect_error(kAwait, ec));
  }
  // Call on the waiter's executor.
  void NotifyHere() { timer_.cancel(); }
  asio::any_io_executor executor() { return timer_.get_executor(); }

 private:
  asio::steady_timer timer_;
};

}  // namespace telemesh::transport::internal
