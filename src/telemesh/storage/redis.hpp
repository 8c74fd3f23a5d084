// A small synchronous Redis client on hiredis: URL parsing, AUTH (password or ACL user), SELECT,
// binary-safe commands, and a bounded reconnect when the server goes away (docs/fleet.md
// "Cluster"). Debian's hiredis 0.14 has no TLS: run Redis on a private network or behind a tunnel.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::storage {

// redis://[user:password@]host:port[/db] ("redis://:password@host:port" for a password alone).
struct RedisUrl {
  std::string host;
  int port = 6379;
  std::string user, password;
  int db = 0;
  // The URL without its password ("redis://user:***@host:port/db"), for messages.
  std::string display;
};
// Errors name the URL (password hidden) and the part that is wrong.
Expected<RedisUrl> ParseRedisUrl(std::string_view url);

struct RedisOptions {
  int timeout_ms = 5000;         // connect and per-command socket timeout
  int reconnect_attempts = 10;   // tries after a lost connection before a command fails
  int reconnect_delay_ms = 100;  // first wait between tries, doubled up to the maximum
  int reconnect_max_delay_ms = 1000;
};

// A reply copied out of hiredis. Server errors ("-ERR ...") are kError with the text in `str`.
struct RedisReply {
  enum class Type { kNil, kString, kStatus, kInteger, kArray, kError };
  Type type = Type::kNil;
  long long integer = 0;
  std::string str;
  std::vector<RedisReply> elements;

  bool is_nil() const { return type == Type::kNil; }
  bool is_error() const { return type == Type::kError; }
};

// One connection; not thread-safe (one per thread or per object, as hiredis contexts are).
class RedisConnection {
 public:
  // Connects, authenticates and selects the database; retries a refused connect as after a loss.
  static Expected<RedisConnection> Connect(std::string_view url, const RedisOptions& options = {});

  RedisConnection(RedisConnection&&) noexcept;
  RedisConnection& operator=(RedisConnection&&) noexcept;
  ~RedisConnection();

  // Sends one command and waits for its reply. A lost connection (a Redis restart) is re-opened
  // with the bounded retries of RedisOptions and the command sent again, so a command may run
  // twice (callers rely on at-least-once). `extra_timeout_ms` lengthens the socket timeout for a
  // blocking command (XREADGROUP BLOCK). Server errors come back as a kError reply.
  Expected<RedisReply> Command(std::span<const std::string_view> args, int extra_timeout_ms = 0);
  // As Command, but a server error becomes an Error naming the URL, the command and the reply.
  Expected<RedisReply> Call(std::span<const std::string_view> args, int extra_timeout_ms = 0);
  Expected<RedisReply> Call(std::initializer_list<std::string_view> args) {
    return Call(std::span<const std::string_view>(args.begin(), args.size()));
  }

  const RedisUrl& url() const;
  // How many times the connection was re-opened after a loss.
  std::uint64_t reconnects() const;

 private:
  struct Impl;
  explicit RedisConnection(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::storage
