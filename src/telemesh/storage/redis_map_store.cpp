#include "telemesh/storage/redis_map_store.hpp"

#include <algorithm>
#include <charconv>
#include <mutex>

#include <fmt/format.h>

namespace telemesh::storage {
namespace {

// Keys (docs/fleet.md "Cluster"): tm:node:<ix>_<iy> (hash: version, seq, state, view),
// tm:hw:<ix>_<iy> (hash: robot -> highest applied seq), tm:applied:<ix>_<iy>:<robot> (sorted set of
// the seqs applied within the window, scored by seq), tm:seq (the change sequence), tm:changes
// (sorted set: node name scored by its last change), tm:index (hash: node name -> "version:seq"),
// tm:robots (hash), tm:meta (hash).
//
// One script applies an update: the id check, the version check and every write happen in one
// atomic step, so two workers on one node, or a redelivered scan, cannot interleave.
// Returns 0 applied, 1 already applied, 2 version conflict.
constexpr std::string_view kApplyScript = R"lua(
local seq = tonumber(ARGV[2])
local window = tonumber(ARGV[3])
local high = tonumber(redis.call('HGET', KEYS[2], ARGV[1]) or '-1')
if high >= 0 and seq <= high - window then return 1 end
if redis.call('ZSCORE', KEYS[3], ARGV[2]) then return 1 end
local version = tonumber(redis.call('HGET', KEYS[1], 'version') or '0')
if version ~= tonumber(ARGV[4]) then return 2 end
local change = redis.call('INCR', KEYS[4])
redis.call('HSET', KEYS[1], 'version', version + 1, 'seq', change, 'state', ARGV[5], 'view', ARGV[6])
redis.call('ZADD', KEYS[3], ARGV[2], ARGV[2])
if seq > high then
  redis.call('HSET', KEYS[2], ARGV[1], ARGV[2])
  redis.call('ZREMRANGEBYSCORE', KEYS[3], '-inf', seq - window)
end
redis.call('ZADD', KEYS[5], change, ARGV[7])
redis.call('HSET', KEYS[6], ARGV[7], (version + 1) .. ':' .. change)
return 0
)lua";

// The current sequence and the nodes changed after ARGV[1], read in one atomic step.
constexpr std::string_view kChangesScript = R"lua(
local out = {redis.call('GET', KEYS[1]) or '0'}
local names = redis.call('ZRANGEBYSCORE', KEYS[2], '(' .. ARGV[1], '+inf')
for _, n in ipairs(names) do
  out[#out + 1] = n
  out[#out + 1] = redis.call('HGET', KEYS[3], n)
end
return out
)lua";

template <typename T>
bool ParseNumber(std::string_view text, T& out) {
  const auto r = std::from_chars(text.data(), text.data() + text.size(), out);
  return r.ec == std::errc() && r.ptr == text.data() + text.size();
}

// "ix_iy" into its parts.
bool ParseName(std::string_view name, std::int32_t& ix, std::int32_t& iy) {
  const size_t u = name.find('_', 1);
  return u != std::string_view::npos && ParseNumber(name.substr(0, u), ix) &&
         ParseNumber(name.substr(u + 1), iy);
}

// "version:seq".
bool ParseIndex(std::string_view text, std::uint64_t& version, std::uint64_t& seq) {
  const size_t c = text.find(':');
  return c != std::string_view::npos && ParseNumber(text.substr(0, c), version) &&
         ParseNumber(text.substr(c + 1), seq);
}

std::string_view AsView(std::span<const std::uint8_t> b) {
  return {reinterpret_cast<const char*>(b.data()), b.size()};
}

std::vector<std::uint8_t> AsBytes(const std::string& s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()),
          reinterpret_cast<const std::uint8_t*>(s.data()) + s.size()};
}

}  // namespace

struct RedisMapStore::Impl {
  RedisConnection conn;
  MapStoreOptions options;
  std::mutex mutex;

  Error Corrupt(std::string_view what) const {
    return Error{ErrorCode::kCorrupt, fmt::format("{}: {}", conn.url().display, what)};
  }
};

RedisMapStore::RedisMapStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RedisMapStore::~RedisMapStore() = default;

Expected<std::unique_ptr<RedisMapStore>> RedisMapStore::Open(std::string_view url,
                                                             const MapStoreOptions& options,
                                                             const RedisOptions& redis) {
  TELEMESH_ASSIGN_OR_RETURN(RedisConnection conn, RedisConnection::Connect(url, redis));
  auto impl = std::unique_ptr<Impl>(new Impl{std::move(conn), options, {}});
  return std::unique_ptr<RedisMapStore>(new RedisMapStore(std::move(impl)));
}

Expected<NodeRecord> RedisMapStore::Get(std::int32_t ix, std::int32_t iy) {
  const std::string key = fmt::format("tm:node:{}_{}", ix, iy);
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r,
                            impl_->conn.Call({"HMGET", key, "version", "seq", "state", "view"}));
  NodeRecord out;
  out.ix = ix;
  out.iy = iy;
  if (r.elements.size() != 4) return Unexpected(impl_->Corrupt(key + ": unexpected HMGET reply"));
  if (r.elements[0].is_nil()) return out;
  if (!ParseNumber(r.elements[0].str, out.version) || !ParseNumber(r.elements[1].str, out.seq)) {
    return Unexpected(impl_->Corrupt(key + ": version or seq is not a number"));
  }
  out.state = AsBytes(r.elements[2].str);
  out.view = AsBytes(r.elements[3].str);
  return out;
}

Expected<ApplyResult> RedisMapStore::Apply(std::int32_t ix, std::int32_t iy,
                                           std::string_view update_id,
                                           std::uint64_t expected_version,
                                           std::span<const std::uint8_t> state,
                                           std::span<const std::uint8_t> view) {
  std::uint32_t robot = 0;
  std::uint64_t seq = 0;
  if (!ParseUpdateId(update_id, robot, seq)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("map store: update id '{}' is not robot:seq", update_id));
  }
  const std::string name = fmt::format("{}_{}", ix, iy);
  const std::string node = "tm:node:" + name, hw = "tm:hw:" + name;
  const std::string applied = fmt::format("tm:applied:{}:{}", name, robot);
  const std::string robot_s = std::to_string(robot), seq_s = std::to_string(seq);
  const std::string window = std::to_string(impl_->options.applied_window);
  const std::string expected = std::to_string(expected_version);
  const std::string_view args[] = {"EVAL",   kApplyScript,  "6",          node,    hw,    applied,
                                   "tm:seq", "tm:changes",  "tm:index",   robot_s, seq_s, window,
                                   expected, AsView(state), AsView(view), name};
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call(args));
  switch (r.integer) {
    case 0:
      return ApplyResult::kApplied;
    case 1:
      return ApplyResult::kAlreadyApplied;
    case 2:
      return ApplyResult::kVersionConflict;
    default:
      return Unexpected(impl_->Corrupt("the apply script returned an unknown result"));
  }
}

Expected<std::vector<NodeVersion>> RedisMapStore::List(std::int32_t min_ix, std::int32_t min_iy,
                                                       std::int32_t max_ix, std::int32_t max_iy) {
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call({"HGETALL", "tm:index"}));
  std::vector<NodeVersion> out;
  for (size_t i = 0; i + 1 < r.elements.size(); i += 2) {
    NodeVersion n;
    if (!ParseName(r.elements[i].str, n.ix, n.iy) ||
        !ParseIndex(r.elements[i + 1].str, n.version, n.seq)) {
      return Unexpected(impl_->Corrupt("tm:index: entry '" + r.elements[i].str + "' is malformed"));
    }
    if (n.ix >= min_ix && n.ix <= max_ix && n.iy >= min_iy && n.iy <= max_iy) out.push_back(n);
  }
  std::sort(out.begin(), out.end(), [](const NodeVersion& a, const NodeVersion& b) {
    return a.ix != b.ix ? a.ix < b.ix : a.iy < b.iy;
  });
  return out;
}

Expected<Changes> RedisMapStore::ChangesSince(std::uint64_t seq) {
  const std::string seq_s = std::to_string(seq);
  const std::string_view args[] = {"EVAL",       kChangesScript, "3",  "tm:seq",
                                   "tm:changes", "tm:index",     seq_s};
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call(args));
  Changes out;
  if (r.elements.empty() || !ParseNumber(r.elements[0].str, out.seq)) {
    return Unexpected(impl_->Corrupt("tm:seq is not a number"));
  }
  for (size_t i = 1; i + 1 < r.elements.size(); i += 2) {
    NodeVersion n;
    if (!ParseName(r.elements[i].str, n.ix, n.iy) ||
        !ParseIndex(r.elements[i + 1].str, n.version, n.seq)) {
      return Unexpected(
          impl_->Corrupt("tm:changes: node '" + r.elements[i].str + "' is malformed"));
    }
    out.nodes.push_back(n);
  }
  return out;
}

Status RedisMapStore::PutRobot(std::uint32_t robot, std::span<const std::uint8_t> state) {
  const std::string id = std::to_string(robot);
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r,
                            impl_->conn.Call({"HSET", "tm:robots", id, AsView(state)}));
  (void)r;
  return {};
}

Expected<std::vector<RobotRecord>> RedisMapStore::Robots() {
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call({"HGETALL", "tm:robots"}));
  std::vector<RobotRecord> out;
  for (size_t i = 0; i + 1 < r.elements.size(); i += 2) {
    RobotRecord rec;
    if (!ParseNumber(r.elements[i].str, rec.robot)) {
      return Unexpected(impl_->Corrupt("tm:robots: '" + r.elements[i].str + "' is not a robot id"));
    }
    rec.state = AsBytes(r.elements[i + 1].str);
    out.push_back(std::move(rec));
  }
  std::sort(out.begin(), out.end(),
            [](const RobotRecord& a, const RobotRecord& b) { return a.robot < b.robot; });
  return out;
}

Status RedisMapStore::PutMeta(std::string_view key, std::string_view value) {
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call({"HSET", "tm:meta", key, value}));
  (void)r;
  return {};
}

Expected<std::optional<std::string>> RedisMapStore::GetMeta(std::string_view key) {
  std::lock_guard lock(impl_->mutex);
  TELEMESH_ASSIGN_OR_RETURN(RedisReply r, impl_->conn.Call({"HGET", "tm:meta", key}));
  if (r.is_nil()) return std::optional<std::string>();
  return std::optional<std::string>(std::move(r.str));
}

}  // namespace telemesh::storage
