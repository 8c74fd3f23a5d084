#include "telemesh/storage/redis.hpp"

#include <hiredis/hiredis.h>
#include <sys/time.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <thread>

#include <fmt/format.h>

namespace telemesh::storage {
namespace {

bool ParseInt(std::string_view text, int& out) {
  if (text.empty()) return false;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && end == text.data() + text.size();
}

timeval ToTimeval(int ms) {
  timeval tv{};
  tv.tv_sec = ms / 1000;
  tv.tv_usec = static_cast<suseconds_t>((ms % 1000) * 1000);
  return tv;
}

RedisReply Copy(const redisReply* r) {
  RedisReply out;
  switch (r->type) {
    case REDIS_REPLY_STRING:
      out.type = RedisReply::Type::kString;
      out.str.assign(r->str, r->len);
      break;
    case REDIS_REPLY_STATUS:
      out.type = RedisReply::Type::kStatus;
      out.str.assign(r->str, r->len);
      break;
    case REDIS_REPLY_ERROR:
      out.type = RedisReply::Type::kError;
      out.str.assign(r->str, r->len);
      break;
    case REDIS_REPLY_INTEGER:
      out.type = RedisReply::Type::kInteger;
      out.integer = r->integer;
      break;
    case REDIS_REPLY_ARRAY:
      out.type = RedisReply::Type::kArray;
      out.elements.reserve(r->elements);
      for (size_t i = 0; i < r->elements; ++i) out.elements.push_back(Copy(r->element[i]));
      break;
    default:
      out.type = RedisReply::Type::kNil;
  }
  return out;
}

struct ContextFree {
  void operator()(redisContext* c) const { redisFree(c); }
};
struct ReplyFree {
  void operator()(void* r) const { freeReplyObject(r); }
};
using ContextPtr = std::unique_ptr<redisContext, ContextFree>;
using ReplyPtr = std::unique_ptr<void, ReplyFree>;

// Whether a server error is one that retrying cannot fix (the server is loading its AOF is not).
bool IsLoading(const RedisReply& r) { return r.is_error() && r.str.rfind("LOADING", 0) == 0; }

}  // namespace

Expected<RedisUrl> ParseRedisUrl(std::string_view url) {
  RedisUrl out;
  constexpr std::string_view kScheme = "redis://";
  if (url.substr(0, kScheme.size()) != kScheme) {
    // The text may hold a password: name it only when it has no user-info part.
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("'{}' is not a Redis URL (redis://[user:password@]host:port[/db])",
                                 url.find('@') == std::string_view::npos ? url : "<hidden>"));
  }
  std::string_view rest = url.substr(kScheme.size());
  const size_t at = rest.rfind('@');
  if (at != std::string_view::npos) {
    const std::string_view auth = rest.substr(0, at);
    rest = rest.substr(at + 1);
    const size_t colon = auth.find(':');
    if (colon == std::string_view::npos) {
      out.password = std::string(auth);  // redis://password@host
    } else {
      out.user = std::string(auth.substr(0, colon));
      out.password = std::string(auth.substr(colon + 1));
    }
  }
  std::string_view hostport = rest;
  const size_t slash = rest.find('/');
  if (slash != std::string_view::npos) {
    hostport = rest.substr(0, slash);
    const std::string_view db = rest.substr(slash + 1);
    if (!db.empty() && (!ParseInt(db, out.db) || out.db < 0)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("redis://{}: database '{}' is not a number", hostport, db));
    }
  }
  const size_t colon = hostport.rfind(':');
  out.host = std::string(hostport.substr(0, colon));
  if (colon != std::string_view::npos) {
    const std::string_view port = hostport.substr(colon + 1);
    if (!ParseInt(port, out.port) || out.port <= 0 || out.port > 65535) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("redis://{}: port '{}' is not in 1..65535", hostport, port));
    }
  }
  if (out.host.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("redis://{}: the URL names no host", hostport));
  }
  std::string auth;
  if (!out.user.empty()) {
    auth = out.user + ":***@";
  } else if (!out.password.empty()) {
    auth = ":***@";
  }
  out.display = fmt::format("redis://{}{}:{}/{}", auth, out.host, out.port, out.db);
  return out;
}

struct RedisConnection::Impl {
  RedisUrl url;
  RedisOptions options;
  ContextPtr ctx;
  std::uint64_t reconnects = 0;

  // One connect, AUTH and SELECT. Auth failures are final (`fatal`), connection failures are not.
  Status Open(bool& fatal) {
    fatal = false;
    ctx.reset(redisConnectWithTimeout(url.host.c_str(), url.port, ToTimeval(options.timeout_ms)));
    if (!ctx) return MakeError(ErrorCode::kIo, fmt::format("{}: out of memory", url.display));
    if (ctx->err) {
      Error e{ErrorCode::kIo, fmt::format("{}: cannot connect: {}", url.display, ctx->errstr)};
      ctx.reset();
      return Unexpected(std::move(e));
    }
    redisSetTimeout(ctx.get(), ToTimeval(options.timeout_ms));
    auto hello = [&](std::span<const std::string_view> args) -> Status {
      auto r = Send(args, 0);
      if (!r) return Unexpected(std::move(r).error());
      if (r->is_error()) {
        if (IsLoading(*r)) return MakeError(ErrorCode::kIo, url.display + ": " + r->str);
        fatal = true;
        return MakeError(ErrorCode::kInvalidArgument,
                         fmt::format("{}: {} refused: {}", url.display, args[0], r->str));
      }
      return {};
    };
    if (!url.password.empty()) {
      if (url.user.empty()) {
        const std::string_view args[] = {"AUTH", url.password};
        TELEMESH_RETURN_IF_ERROR(hello(args));
      } else {
        const std::string_view args[] = {"AUTH", url.user, url.password};
        TELEMESH_RETURN_IF_ERROR(hello(args));
      }
    }
    if (url.db != 0) {
      const std::string db = std::to_string(url.db);
      const std::string_view args[] = {"SELECT", db};
      TELEMESH_RETURN_IF_ERROR(hello(args));
    }
    // A server still loading its append-only file answers LOADING until it is done.
    const std::string_view ping[] = {"PING"};
    TELEMESH_RETURN_IF_ERROR(hello(ping));
    return {};
  }

  // Opens with the bounded retries; `first` only changes the message.
  Status OpenWithRetries() {
    int delay = options.reconnect_delay_ms;
    Error last;
    const int attempts = std::max(1, options.reconnect_attempts);
    for (int i = 0; i < attempts; ++i) {
      if (i > 0) {
        std::this_thread::sleep_for(std::chrono::milliseconds(delay));
        delay = std::min(delay * 2, options.reconnect_max_delay_ms);
      }
      bool fatal = false;
      auto s = Open(fatal);
      if (s) return {};
      last = std::move(s).error();
      if (fatal) return Unexpected(std::move(last));
    }
    return MakeError(ErrorCode::kIo,
                     fmt::format("{} (gave up after {} attempts)", last.message, attempts));
  }

  // One round trip; a null result is a transport error (the context is then unusable).
  Expected<RedisReply> Send(std::span<const std::string_view> args, int extra_timeout_ms) {
    std::vector<const char*> argv(args.size());
    std::vector<size_t> lens(args.size());
    for (size_t i = 0; i < args.size(); ++i) {
      argv[i] = args[i].data();
      lens[i] = args[i].size();
    }
    if (extra_timeout_ms > 0) {
      redisSetTimeout(ctx.get(), ToTimeval(options.timeout_ms + extra_timeout_ms));
    }
    ReplyPtr reply(
        redisCommandArgv(ctx.get(), static_cast<int>(args.size()), argv.data(), lens.data()));
    if (extra_timeout_ms > 0 && ctx && !ctx->err) {
      redisSetTimeout(ctx.get(), ToTimeval(options.timeout_ms));
    }
    if (!reply) {
      Error e{ErrorCode::kIo,
              fmt::format("{}: {}: connection lost: {}", url.display, args.empty() ? "" : args[0],
                          ctx->errstr[0] ? ctx->errstr : "no reply")};
      ctx.reset();
      return Unexpected(std::move(e));
    }
    return Copy(static_cast<const redisReply*>(reply.get()));
  }
};

RedisConnection::RedisConnection(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RedisConnection::RedisConnection(RedisConnection&&) noexcept = default;
RedisConnection& RedisConnection::operator=(RedisConnection&&) noexcept = default;
RedisConnection::~RedisConnection() = default;

Expected<RedisConnection> RedisConnection::Connect(std::string_view url,
                                                   const RedisOptions& options) {
  auto impl = std::make_unique<Impl>();
  TELEMESH_ASSIGN_OR_RETURN(impl->url, ParseRedisUrl(url));
  impl->options = options;
  TELEMESH_RETURN_IF_ERROR(impl->OpenWithRetries());
  return RedisConnection(std::move(impl));
}

Expected<RedisReply> RedisConnection::Command(std::span<const std::string_view> args,
                                              int extra_timeout_ms) {
  Impl& m = *impl_;
  if (!m.ctx) {
    TELEMESH_RETURN_IF_ERROR(m.OpenWithRetries());
    ++m.reconnects;
  }
  auto r = m.Send(args, extra_timeout_ms);
  if (r && !IsLoading(*r)) return r;
  // The server went away (or restarted and is loading): re-open with bounded retries, send again.
  m.ctx.reset();
  TELEMESH_RETURN_IF_ERROR(m.OpenWithRetries());
  ++m.reconnects;
  return m.Send(args, extra_timeout_ms);
}

Expected<RedisReply> RedisConnection::Call(std::span<const std::string_view> args,
                                           int extra_timeout_ms) {
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, Command(args, extra_timeout_ms));
  if (r.is_error()) {
    return MakeError(ErrorCode::kIo, fmt::format("{}: {}: {}", impl_->url.display,
                                                 args.empty() ? "" : args[0], r.str));
  }
  return r;
}

const RedisUrl& RedisConnection::url() const { return impl_->url; }
std::uint64_t RedisConnection::reconnects() const { return impl_->reconnects; }

}  // namespace telemesh::storage
