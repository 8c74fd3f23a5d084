// A client of the relay (docs/relay.md), usable from ordinary threads: it runs its own io thread.
// URLs: tcp://host:port/room/NAME, tls://..., ws://host:port/room/NAME, wss://...; an optional
// ?token=T fills the hello's token (the URL is never logged with it).
// No Asio in this header.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/codec/messages.hpp"
#include "telemesh/codec/wire.hpp"
#include "telemesh/core/expected.hpp"

namespace telemesh::transport {

// A received message: owns its bytes (header + payload as on the wire) with the parsed header.
struct Message {
  codec::MessageHeader header;
  std::vector<std::uint8_t> bytes;
  std::span<const std::uint8_t> payload() const {
    return std::span<const std::uint8_t>(bytes).subspan(codec::kHeaderSize);
  }
};

struct ClientOptions {
  std::string ca_file;  // tls/wss: trust this PEM CA or certificate (else the system's CAs)
  std::size_t send_queue_bytes = 8u << 20;    // Send() refuses beyond this
  std::size_t send_queue_messages = 256;      //
  std::size_t receive_queue_messages = 1024;  // reading pauses while this many wait for Receive
  int receive_buffer_bytes = 0;               // > 0: the socket's SO_RCVBUF (tests of slow links)
  codec::WireLimits limits;
  std::chrono::milliseconds stats_interval{1000};  // clock-sample stats to the relay (0: none)
  // Viewers: take live messages (mesh frames, audio) over UDP when the relay offers it
  // (docs/relay.md, "UDP"); Receive() returns them like the others. Without an offer, TCP/WS.
  bool udp = false;
  int udp_drop_datagram = -1;  // tests of loss: discard the Nth UDP datagram (0-based; -1: none)
};

// Splits a relay URL; exposed for tests and the CLI. The token is the ?token= value (or empty).
struct RelayUrl {
  std::string scheme;  // "tcp", "tls", "ws", "wss"
  std::string host;
  std::uint16_t port = 0;
  std::string room;
  std::string token;
};
Expected<RelayUrl> ParseRelayUrl(std::string_view url);

class Client {
 public:
  // Connects, sends `hello` (room and token from the URL when the hello leaves them empty) and
  // waits for the welcome. An ErrorMessage from the relay becomes an error whose message starts
  // "<code>: " (e.g. "auth: ..."). Everything (DNS, connect, TLS, hello) must fit in `timeout`.
  static Expected<std::unique_ptr<Client>> Connect(std::string_view url, codec::Hello hello,
                                                   std::chrono::milliseconds timeout,
                                                   const ClientOptions& options = {});
  ~Client();  // Close()
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  std::uint32_t client_id() const;
  // Relay clock minus this host's NowNs(), from the welcome and refined by stats clock samples
  // (the sample with the smallest round trip wins). Thread-safe.
  std::int64_t clock_offset_ns() const;
  std::int64_t round_trip_ns() const;  // of the sample clock_offset_ns() comes from
  // True once the relay confirmed this viewer's UDP subscription (ClientOptions::udp): live
  // messages then arrive over UDP. Thread-safe.
  bool udp_active() const;

  // Queues one whole wire message; never blocks. False when the queue is full (the message is
  // dropped) or the connection is closed. Thread-safe.
  bool Send(std::shared_ptr<const std::vector<std::uint8_t>> message);
  std::size_t queued_bytes() const;
  // Measured throughput over the last second, kbit/s.
  double send_kbps() const;
  double receive_kbps() const;

  // The next message from the relay, std::nullopt after `timeout`, or the error that ended the
  // connection (an ErrorMessage from the relay reads "<code>: <message>"). Welcome and the relay's
  // clock samples are handled here; relay stats are returned too. Thread-safe with one reader.
  Expected<std::optional<Message>> Receive(std::chrono::milliseconds timeout);

  // Sends Bye (after what is queued, within a short grace period) and closes. Idempotent.
  void Close(std::string_view reason = "done");

  struct Impl;

 private:
  explicit Client(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::transport
