#include "telemesh/fleet/broker.hpp"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>

#include <fmt/format.h>

namespace telemesh::fleet {
namespace {

using storage::RedisReply;

// The payload's field name in every stream entry.
constexpr std::string_view kPayloadField = "p";

std::string_view AsView(std::span<const std::uint8_t> b) {
  return {reinterpret_cast<const char*>(b.data()), b.size()};
}

std::vector<std::uint8_t> AsBytes(std::string_view s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()),
          reinterpret_cast<const std::uint8_t*>(s.data()) + s.size()};
}

template <typename T>
bool ParseNumber(std::string_view text, T& out) {
  const auto r = std::from_chars(text.data(), text.data() + text.size(), out);
  return r.ec == std::errc() && r.ptr == text.data() + text.size();
}

std::string DeadStream(std::string_view stream) { return std::string(stream) + ":dead"; }

// A stream entry id "<ms>-<n>".
struct EntryId {
  std::uint64_t ms = 0, n = 0;
  friend auto operator<=>(const EntryId&, const EntryId&) = default;
  std::string ToString() const { return fmt::format("{}-{}", ms, n); }
};

bool ParseEntryId(std::string_view text, EntryId& id) {
  const size_t dash = text.find('-');
  if (dash == std::string_view::npos) return false;
  return ParseNumber(text.substr(0, dash), id.ms) && ParseNumber(text.substr(dash + 1), id.n);
}

}  // namespace

Expected<DeadLetterFields> ParseDeadLetter(const StreamEntry& dead) {
  DeadLetterFields out;
  bool has_reason = false;
  for (const auto& [k, v] : dead.fields) {
    if (k == "reason") {
      out.reason = v;
      has_reason = true;
    } else if (k == "source_stream") {
      out.source_stream = v;
    } else if (k == "source_id") {
      out.source_id = v;
    } else if (k == "deliveries" && !ParseNumber(v, out.deliveries)) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{} {}: deliveries '{}' is not a number",
                                                        dead.stream, dead.id, v));
    }
  }
  if (!has_reason) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{} {}: not a dead letter (no reason field)",
                                                      dead.stream, dead.id));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Redis Streams

struct RedisBroker::Impl {
  storage::RedisConnection conn;
  RedisBrokerOptions options;

  Error Corrupt(std::string_view what) const {
    return Error{ErrorCode::kCorrupt,
                 fmt::format("{}: unexpected reply: {}", conn.url().display, what)};
  }

  // One entry [id, [field, value, ...]] of an XREADGROUP / XAUTOCLAIM / XRANGE reply.
  Expected<StreamEntry> ParseEntry(std::string_view stream, const RedisReply& r) const {
    if (r.elements.size() != 2) return Unexpected(Corrupt("a stream entry is not [id, fields]"));
    StreamEntry e;
    e.stream = std::string(stream);
    e.id = r.elements[0].str;
    const auto& f = r.elements[1].elements;
    for (size_t i = 0; i + 1 < f.size(); i += 2) {
      if (f[i].str == kPayloadField) {
        e.payload = AsBytes(f[i + 1].str);
      } else {
        e.fields.emplace_back(f[i].str, f[i + 1].str);
      }
    }
    return e;
  }
};

RedisBroker::RedisBroker(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RedisBroker::~RedisBroker() = default;

Expected<std::unique_ptr<RedisBroker>> RedisBroker::Connect(std::string_view url,
                                                            const RedisBrokerOptions& options) {
  TELEMESH_ASSIGN_OR_RETURN(storage::RedisConnection conn,
                            storage::RedisConnection::Connect(url, options.redis));
  auto impl = std::unique_ptr<Impl>(new Impl{std::move(conn), options});
  return std::unique_ptr<RedisBroker>(new RedisBroker(std::move(impl)));
}

std::uint64_t RedisBroker::reconnects() const { return impl_->conn.reconnects(); }

Expected<std::string> RedisBroker::Publish(std::string_view stream,
                                           std::span<const std::uint8_t> payload,
                                           std::size_t maxlen) {
  const std::string n = std::to_string(maxlen);
  RedisReply r;
  if (maxlen > 0) {
    // "~": Redis trims whole radix-tree nodes, so the stream holds at least maxlen entries and at
    // most about one node (stream-node-max-entries, 100) more; exact trimming costs more per XADD.
    const std::string_view args[] = {"XADD", stream, "MAXLEN",      "~",
                                     n,      "*",    kPayloadField, AsView(payload)};
    TELEMESH_ASSIGN_OR_RETURN(r, impl_->conn.Call(args));
  } else {
    const std::string_view args[] = {"XADD", stream, "*", kPayloadField, AsView(payload)};
    TELEMESH_ASSIGN_OR_RETURN(r, impl_->conn.Call(args));
  }
  return std::move(r.str);
}

Status RedisBroker::EnsureGroup(std::string_view stream, std::string_view group) {
  const std::string_view args[] = {"XGROUP", "CREATE", stream, group, "0", "MKSTREAM"};
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Command(args));
  if (r.is_error() && r.str.rfind("BUSYGROUP", 0) != 0) {
    return MakeError(ErrorCode::kIo, fmt::format("{}: XGROUP CREATE {} {}: {}",
                                                 impl_->conn.url().display, stream, group, r.str));
  }
  return {};
}

Expected<std::vector<StreamEntry>> RedisBroker::Read(std::string_view group,
                                                     std::string_view consumer,
                                                     std::span<const std::string> streams,
                                                     std::size_t count, int block_ms) {
  std::vector<StreamEntry> out;
  if (streams.empty()) return out;
  const std::string n = std::to_string(std::max<std::size_t>(count, 1));
  const std::string block = std::to_string(block_ms);
  std::vector<std::string_view> args = {"XREADGROUP", "GROUP", group, consumer, "COUNT", n};
  if (block_ms > 0) args.insert(args.end(), {"BLOCK", block});
  args.push_back("STREAMS");
  for (const auto& s : streams) args.push_back(s);
  for (size_t i = 0; i < streams.size(); ++i) args.push_back(">");
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call(args, std::max(block_ms, 0)));
  if (r.is_nil()) return out;  // timed out
  for (const RedisReply& s : r.elements) {
    if (s.elements.size() != 2) return Unexpected(impl_->Corrupt("XREADGROUP stream record"));
    for (const RedisReply& e : s.elements[1].elements) {
      TELEMESH_ASSIGN_OR_RETURN(StreamEntry entry, impl_->ParseEntry(s.elements[0].str, e));
      out.push_back(std::move(entry));
    }
  }
  return out;
}

Status RedisBroker::Ack(std::string_view stream, std::string_view group, std::string_view id) {
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call({"XACK", stream, group, id}));
  (void)r;
  return {};
}

Expected<std::vector<StreamEntry>> RedisBroker::Claim(std::string_view stream,
                                                      std::string_view group,
                                                      std::string_view consumer, int min_idle_ms,
                                                      std::size_t count) {
  std::vector<StreamEntry> out;
  std::string cursor = "0-0";
  const std::string idle = std::to_string(std::max(min_idle_ms, 0));
  // XAUTOCLAIM scans the pending list from a cursor; a few rounds reach `count` even when trimmed
  // entries (which it drops) fill a round.
  for (int round = 0; round < 16 && out.size() < count; ++round) {
    const std::string n = std::to_string(count - out.size());
    const std::string_view args[] = {"XAUTOCLAIM", stream, group,   consumer,
                                     idle,         cursor, "COUNT", n};
    TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call(args));
    if (r.elements.size() < 2) return Unexpected(impl_->Corrupt("XAUTOCLAIM"));
    for (const RedisReply& e : r.elements[1].elements) {
      if (e.elements.size() != 2 || e.elements[1].is_nil()) continue;  // trimmed meanwhile
      TELEMESH_ASSIGN_OR_RETURN(StreamEntry entry, impl_->ParseEntry(stream, e));
      out.push_back(std::move(entry));
    }
    cursor = r.elements[0].str;
    if (cursor == "0-0") break;
  }
  if (out.empty()) return out;
  // XAUTOCLAIM does not return delivery counts; XPENDING over the claimed range does.
  const std::string n = std::to_string(out.size());
  const std::string_view args[] = {"XPENDING",    stream, group,   out.front().id,
                                   out.back().id, n,      consumer};
  TELEMESH_ASSIGN_OR_RETURN(RedisReply p, impl_->conn.Call(args));
  std::map<std::string, std::uint64_t, std::less<>> deliveries;
  for (const RedisReply& e : p.elements) {
    if (e.elements.size() == 4) {
      deliveries[e.elements[0].str] = static_cast<std::uint64_t>(e.elements[3].integer);
    }
  }
  for (StreamEntry& e : out) {
    if (auto it = deliveries.find(e.id); it != deliveries.end()) e.deliveries = it->second;
  }
  return out;
}

Status RedisBroker::DeadLetter(std::string_view group, const StreamEntry& entry,
                               std::string_view reason) {
  const std::string dead = DeadStream(entry.stream);
  const std::string maxlen = std::to_string(impl_->options.dead_maxlen);
  const std::string deliveries = std::to_string(entry.deliveries);
  const std::string_view args[] = {
      "XADD",          dead,         "MAXLEN",      "~",
      maxlen,          "*",          "reason",      reason,
      "source_stream", entry.stream, "source_id",   entry.id,
      "deliveries",    deliveries,   kPayloadField, AsView(entry.payload)};
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call(args));
  (void)r;
  return Ack(entry.stream, group, entry.id);
}

Expected<StreamLag> RedisBroker::Lag(std::string_view stream, std::string_view group) {
  StreamLag lag;
  TELEMESH_ASSIGN_OR_RETURN(RedisReply len, impl_->conn.Call({"XLEN", stream}));
  lag.length = static_cast<std::uint64_t>(len.integer);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply groups, impl_->conn.Call({"XINFO", "GROUPS", stream}));
  for (const RedisReply& g : groups.elements) {
    std::string name, last_delivered;
    const RedisReply* lag_field = nullptr;
    for (size_t i = 0; i + 1 < g.elements.size(); i += 2) {
      const std::string& k = g.elements[i].str;
      const RedisReply& v = g.elements[i + 1];
      if (k == "name") name = v.str;
      if (k == "pending") lag.pending = static_cast<std::uint64_t>(v.integer);
      if (k == "last-delivered-id") last_delivered = v.str;
      if (k == "lag") lag_field = &v;
    }
    if (name != group) continue;
    if (lag_field && lag_field->type == RedisReply::Type::kInteger) {
      lag.undelivered = static_cast<std::uint64_t>(lag_field->integer);
      return lag;
    }
    // Redis reports no lag after deletions inside the stream: count the entries after the last
    // delivered id (the stream is bounded, so this is at most maxlen ids).
    std::string from = "(" + last_delivered;
    for (;;) {
      const std::string_view args[] = {"XRANGE", stream, from, "+", "COUNT", "1000"};
      TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call(args));
      lag.undelivered += r.elements.size();
      if (r.elements.size() < 1000) break;
      from = "(" + r.elements.back().elements[0].str;
    }
    return lag;
  }
  return MakeError(ErrorCode::kNotFound, fmt::format("{}: stream {} has no consumer group {}",
                                                     impl_->conn.url().display, stream, group));
}

// ---------------------------------------------------------------------------------------------
// In-process queues with the same semantics

namespace {
using Clock = std::chrono::steady_clock;

struct MemEntry {
  EntryId id;
  std::vector<std::uint8_t> payload;
  std::vector<std::pair<std::string, std::string>> fields;
};
struct MemPending {
  std::string consumer;
  Clock::time_point delivered;
  std::uint64_t deliveries = 0;
};
struct MemGroup {
  EntryId last_delivered;
  std::map<EntryId, MemPending> pending;
};
struct MemStream {
  std::deque<MemEntry> entries;  // by id
  EntryId last;
  std::map<std::string, MemGroup, std::less<>> groups;

  // The first entry with id > `after`.
  std::deque<MemEntry>::const_iterator After(EntryId after) const {
    return std::upper_bound(entries.begin(), entries.end(), after,
                            [](const EntryId& a, const MemEntry& e) { return a < e.id; });
  }
  const MemEntry* Find(EntryId id) const {
    auto it = std::lower_bound(entries.begin(), entries.end(), id,
                               [](const MemEntry& e, const EntryId& a) { return e.id < a; });
    return it != entries.end() && it->id == id ? &*it : nullptr;
  }
};
}  // namespace

struct MemoryBroker::State {
  std::mutex mutex;
  std::condition_variable published;
  std::map<std::string, MemStream, std::less<>> streams;

  MemStream& StreamOf(std::string_view name) {
    auto it = streams.find(name);
    if (it == streams.end()) it = streams.emplace(std::string(name), MemStream{}).first;
    return it->second;
  }
  Expected<MemGroup*> GroupOf(std::string_view stream, std::string_view group) {
    auto s = streams.find(stream);
    if (s != streams.end()) {
      auto g = s->second.groups.find(group);
      if (g != s->second.groups.end()) return &g->second;
    }
    return MakeError(
        ErrorCode::kNotFound,
        fmt::format("memory broker: stream {} has no consumer group {} (NOGROUP)", stream, group));
  }

  std::string Append(std::string_view stream, std::vector<std::uint8_t> payload,
                     std::vector<std::pair<std::string, std::string>> fields, std::size_t maxlen) {
    MemStream& s = StreamOf(stream);
    // Ids as Redis makes them: the wall clock's milliseconds, a counter within one millisecond.
    const auto ms =
        static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                       std::chrono::system_clock::now().time_since_epoch())
                                       .count());
    EntryId id = ms > s.last.ms ? EntryId{ms, 0} : EntryId{s.last.ms, s.last.n + 1};
    s.last = id;
    s.entries.push_back({id, std::move(payload), std::move(fields)});
    // Exact trimming: the in-process bound is a memory bound. Pending entries stay pending, as in
    // Redis; Claim drops them.
    while (maxlen > 0 && s.entries.size() > maxlen) s.entries.pop_front();
    published.notify_all();
    return id.ToString();
  }
};

MemoryBroker::MemoryBroker() : state_(std::make_unique<State>()) {}
MemoryBroker::~MemoryBroker() = default;

Expected<std::string> MemoryBroker::Publish(std::string_view stream,
                                            std::span<const std::uint8_t> payload,
                                            std::size_t maxlen) {
  std::lock_guard lock(state_->mutex);
  return state_->Append(stream, {payload.begin(), payload.end()}, {}, maxlen);
}

Status MemoryBroker::EnsureGroup(std::string_view stream, std::string_view group) {
  std::lock_guard lock(state_->mutex);
  MemStream& s = state_->StreamOf(stream);
  if (s.groups.find(group) == s.groups.end()) s.groups.emplace(std::string(group), MemGroup{});
  return {};
}

Expected<std::vector<StreamEntry>> MemoryBroker::Read(std::string_view group,
                                                      std::string_view consumer,
                                                      std::span<const std::string> streams,
                                                      std::size_t count, int block_ms) {
  const auto deadline = Clock::now() + std::chrono::milliseconds(std::max(block_ms, 0));
  count = std::max<std::size_t>(count, 1);
  std::unique_lock lock(state_->mutex);
  std::vector<StreamEntry> out;
  for (;;) {
    const auto now = Clock::now();
    for (const std::string& name : streams) {
      TELEMESH_ASSIGN_OR_RETURN(MemGroup * g, state_->GroupOf(name, group));
      MemStream& s = state_->streams.find(name)->second;
      std::size_t taken = 0;
      for (auto it = s.After(g->last_delivered); it != s.entries.end() && taken < count;
           ++it, ++taken) {
        g->last_delivered = it->id;
        g->pending[it->id] = MemPending{std::string(consumer), now, 1};
        out.push_back({name, it->id.ToString(), it->payload, 1, it->fields});
      }
    }
    if (!out.empty() || block_ms <= 0) return out;
    if (state_->published.wait_until(lock, deadline) == std::cv_status::timeout) {
      // One last look: a publish may have raced the timeout.
      block_ms = 0;
    }
  }
}

Status MemoryBroker::Ack(std::string_view stream, std::string_view group, std::string_view id) {
  EntryId eid;
  if (!ParseEntryId(id, eid)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("memory broker: '{}' is not a stream entry id", id));
  }
  std::lock_guard lock(state_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(MemGroup * g, state_->GroupOf(stream, group));
  g->pending.erase(eid);
  return {};
}

Expected<std::vector<StreamEntry>> MemoryBroker::Claim(std::string_view stream,
                                                       std::string_view group,
                                                       std::string_view consumer, int min_idle_ms,
                                                       std::size_t count) {
  std::lock_guard lock(state_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(MemGroup * g, state_->GroupOf(stream, group));
  const MemStream& s = state_->streams.find(stream)->second;
  const auto now = Clock::now();
  const auto min_idle = std::chrono::milliseconds(std::max(min_idle_ms, 0));
  std::vector<StreamEntry> out;
  for (auto it = g->pending.begin(); it != g->pending.end() && out.size() < count;) {
    if (now - it->second.delivered < min_idle) {
      ++it;
      continue;
    }
    const MemEntry* e = s.Find(it->first);
    if (!e) {  // trimmed: nothing left to deliver
      it = g->pending.erase(it);
      continue;
    }
    it->second.consumer = std::string(consumer);
    it->second.delivered = now;
    ++it->second.deliveries;
    out.push_back(
        {std::string(stream), e->id.ToString(), e->payload, it->second.deliveries, e->fields});
    ++it;
  }
  return out;
}

Status MemoryBroker::DeadLetter(std::string_view group, const StreamEntry& entry,
                                std::string_view reason) {
  {
    std::lock_guard lock(state_->mutex);
    state_->Append(DeadStream(entry.stream), entry.payload,
                   {{"reason", std::string(reason)},
                    {"source_stream", entry.stream},
                    {"source_id", entry.id},
                    {"deliveries", std::to_string(entry.deliveries)}},
                   10000);
  }
  return Ack(entry.stream, group, entry.id);
}

Expected<StreamLag> MemoryBroker::Lag(std::string_view stream, std::string_view group) {
  std::lock_guard lock(state_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(MemGroup * g, state_->GroupOf(stream, group));
  const MemStream& s = state_->streams.find(stream)->second;
  StreamLag lag;
  lag.length = s.entries.size();
  lag.undelivered = static_cast<std::uint64_t>(s.entries.end() - s.After(g->last_delivered));
  lag.pending = g->pending.size();
  return lag;
}

}  // namespace telemesh::fleet
