#include "telemesh/storage/sqlite_map_store.hpp"

#include <sqlite3.h>

#include <mutex>

#include <fmt/format.h>

namespace telemesh::storage {
namespace {

// The schema (docs/fleet.md "Cluster"). `applied` holds, per node and robot, the scan seqs
// applied within the window below `high_water.high`.
constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS nodes (
  ix INTEGER NOT NULL, iy INTEGER NOT NULL, version INTEGER NOT NULL, seq INTEGER NOT NULL,
  state BLOB NOT NULL, view BLOB NOT NULL, PRIMARY KEY (ix, iy)) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS nodes_by_seq ON nodes (seq);
CREATE TABLE IF NOT EXISTS applied (
  ix INTEGER NOT NULL, iy INTEGER NOT NULL, robot INTEGER NOT NULL, seq INTEGER NOT NULL,
  PRIMARY KEY (ix, iy, robot, seq)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS high_water (
  ix INTEGER NOT NULL, iy INTEGER NOT NULL, robot INTEGER NOT NULL, high INTEGER NOT NULL,
  PRIMARY KEY (ix, iy, robot)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS robots (robot INTEGER PRIMARY KEY, state BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS counters (name TEXT PRIMARY KEY, value INTEGER NOT NULL);
INSERT OR IGNORE INTO counters VALUES ('change_seq', 0);
)sql";

// A prepared statement; reset on destruction so the cached one can run again.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql, Error& error, const std::string& path) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
      error = Error{ErrorCode::kIo, fmt::format("{}: {}", path, sqlite3_errmsg(db))};
    }
  }
  ~Stmt() { sqlite3_finalize(stmt_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  bool ok() const { return stmt_ != nullptr; }

  Stmt& Bind(int i, std::int64_t v) {
    sqlite3_bind_int64(stmt_, i, v);
    return *this;
  }
  Stmt& Bind(int i, std::span<const std::uint8_t> blob) {
    sqlite3_bind_blob64(stmt_, i, blob.empty() ? "" : static_cast<const void*>(blob.data()),
                        blob.size(), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& Bind(int i, std::string_view text) {
    sqlite3_bind_blob64(stmt_, i, text.empty() ? "" : text.data(), text.size(), SQLITE_TRANSIENT);
    return *this;
  }
  // SQLITE_ROW, SQLITE_DONE or an error code.
  int Step() { return sqlite3_step(stmt_); }
  std::int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  std::vector<std::uint8_t> Blob(int col) const {
    const auto* p = static_cast<const std::uint8_t*>(sqlite3_column_blob(stmt_, col));
    const int n = sqlite3_column_bytes(stmt_, col);
    return p ? std::vector<std::uint8_t>(p, p + n) : std::vector<std::uint8_t>{};
  }

 private:
  sqlite3_stmt* stmt_ = nullptr;
};

}  // namespace

struct SqliteMapStore::Impl {
  std::string path;
  MapStoreOptions options;
  sqlite3* db = nullptr;
  std::mutex mutex;

  ~Impl() { sqlite3_close_v2(db); }

  Error Fail(std::string_view what) const {
    return Error{ErrorCode::kIo, fmt::format("{}: {}: {}", path, what, sqlite3_errmsg(db))};
  }
  Status Exec(const char* sql) {
    char* msg = nullptr;
    if (sqlite3_exec(db, sql, nullptr, nullptr, &msg) != SQLITE_OK) {
      Error e{ErrorCode::kIo, fmt::format("{}: {}", path, msg ? msg : sqlite3_errmsg(db))};
      sqlite3_free(msg);
      return Unexpected(std::move(e));
    }
    return {};
  }
  // Runs a statement that returns no rows.
  Status Done(Stmt& s, std::string_view what) {
    if (s.Step() != SQLITE_DONE) return Unexpected(Fail(what));
    return {};
  }
  // Rolls back unless committed.
  class Transaction {
   public:
    explicit Transaction(Impl* impl) : impl_(impl) {}
    ~Transaction() {
      if (open_) (void)impl_->Exec("ROLLBACK");
    }
    Status Begin(const char* sql = "BEGIN IMMEDIATE") {
      TELEMESH_RETURN_IF_ERROR(impl_->Exec(sql));
      open_ = true;
      return {};
    }
    Status Commit() {
      TELEMESH_RETURN_IF_ERROR(impl_->Exec("COMMIT"));
      open_ = false;
      return {};
    }

   private:
    Impl* impl_;
    bool open_ = false;
  };
};

SqliteMapStore::SqliteMapStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SqliteMapStore::~SqliteMapStore() = default;

Expected<std::unique_ptr<SqliteMapStore>> SqliteMapStore::Open(const std::filesystem::path& path,
                                                               const MapStoreOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->path = path.string();
  impl->options = options;
  if (path.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, "map store: the path is empty");
  }
  if (path.has_parent_path() && !std::filesystem::is_directory(path.parent_path())) {
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: the folder {} does not exist",
                                                       impl->path, path.parent_path().string()));
  }
  const int rc = sqlite3_open_v2(impl->path.c_str(), &impl->db,
                                 SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  if (rc != SQLITE_OK) {
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot open: {}", impl->path,
                                 impl->db ? sqlite3_errmsg(impl->db) : sqlite3_errstr(rc)));
  }
  sqlite3_busy_timeout(impl->db, options.busy_timeout_ms);
  // WAL: readers (the map server) never block the writer; NORMAL sync is durable at checkpoints
  // and safe against corruption, which is what a map rebuilt from scans needs.
  auto s = impl->Exec("PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;");
  if (!s) {
    return MakeError(ErrorCode::kIo,
                     fmt::format("{} (is it a SQLite map store?)", s.error().message));
  }
  TELEMESH_RETURN_IF_ERROR(impl->Exec(kSchema));
  return std::unique_ptr<SqliteMapStore>(new SqliteMapStore(std::move(impl)));
}

Expected<NodeRecord> SqliteMapStore::Get(std::int32_t ix, std::int32_t iy) {
  std::lock_guard lock(impl_->mutex);
  Error err;
  Stmt s(impl_->db, "SELECT version, seq, state, view FROM nodes WHERE ix = ? AND iy = ?", err,
         impl_->path);
  if (!s.ok()) return Unexpected(err);
  s.Bind(1, ix).Bind(2, iy);
  NodeRecord out;
  out.ix = ix;
  out.iy = iy;
  const int rc = s.Step();
  if (rc == SQLITE_ROW) {
    out.version = static_cast<std::uint64_t>(s.Int(0));
    out.seq = static_cast<std::uint64_t>(s.Int(1));
    out.state = s.Blob(2);
    out.view = s.Blob(3);
  } else if (rc != SQLITE_DONE) {
    return Unexpected(impl_->Fail("reading a node"));
  }
  return out;
}

Expected<ApplyResult> SqliteMapStore::Apply(std::int32_t ix, std::int32_t iy,
                                            std::string_view update_id,
                                            std::uint64_t expected_version,
                                            std::span<const std::uint8_t> state,
                                            std::span<const std::uint8_t> view) {
  std::uint32_t robot = 0;
  std::uint64_t scan = 0;
  if (!ParseUpdateId(update_id, robot, scan)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("map store: update id '{}' is not robot:seq", update_id));
  }
  const auto seq = static_cast<std::int64_t>(scan);
  const auto window = static_cast<std::int64_t>(impl_->options.applied_window);
  std::lock_guard lock(impl_->mutex);
  Impl& m = *impl_;
  Error err;
  Impl::Transaction tx(&m);
  TELEMESH_RETURN_IF_ERROR(tx.Begin());

  std::int64_t high = -1;
  {
    Stmt s(m.db, "SELECT high FROM high_water WHERE ix = ? AND iy = ? AND robot = ?", err, m.path);
    if (!s.ok()) return Unexpected(err);
    s.Bind(1, ix).Bind(2, iy).Bind(3, robot);
    if (s.Step() == SQLITE_ROW) high = s.Int(0);
  }
  if (high >= 0 && seq <= high - window) return ApplyResult::kAlreadyApplied;
  {
    Stmt s(m.db, "SELECT 1 FROM applied WHERE ix = ? AND iy = ? AND robot = ? AND seq = ?", err,
           m.path);
    if (!s.ok()) return Unexpected(err);
    s.Bind(1, ix).Bind(2, iy).Bind(3, robot).Bind(4, seq);
    if (s.Step() == SQLITE_ROW) return ApplyResult::kAlreadyApplied;
  }
  std::uint64_t version = 0;
  {
    Stmt s(m.db, "SELECT version FROM nodes WHERE ix = ? AND iy = ?", err, m.path);
    if (!s.ok()) return Unexpected(err);
    s.Bind(1, ix).Bind(2, iy);
    if (s.Step() == SQLITE_ROW) version = static_cast<std::uint64_t>(s.Int(0));
  }
  if (version != expected_version) return ApplyResult::kVersionConflict;

  std::int64_t change = 0;
  {
    Stmt s(m.db, "UPDATE counters SET value = value + 1 WHERE name = 'change_seq' RETURNING value",
           err, m.path);
    if (!s.ok()) return Unexpected(err);
    if (s.Step() != SQLITE_ROW) return Unexpected(m.Fail("bumping the change sequence"));
    change = s.Int(0);
  }
  {
    Stmt s(m.db,
           "INSERT INTO nodes (ix, iy, version, seq, state, view) VALUES (?, ?, ?, ?, ?, ?) "
           "ON CONFLICT (ix, iy) DO UPDATE SET version = excluded.version, seq = excluded.seq, "
           "state = excluded.state, view = excluded.view",
           err, m.path);
    if (!s.ok()) return Unexpected(err);
    s.Bind(1, ix).Bind(2, iy).Bind(3, static_cast<std::int64_t>(version + 1)).Bind(4, change);
    s.Bind(5, state).Bind(6, view);
    TELEMESH_RETURN_IF_ERROR(m.Done(s, "writing a node"));
  }
  {
    Stmt s(m.db, "INSERT INTO applied (ix, iy, robot, seq) VALUES (?, ?, ?, ?)", err, m.path);
    if (!s.ok()) return Unexpected(err);
    s.Bind(1, ix).Bind(2, iy).Bind(3, robot).Bind(4, seq);
    TELEMESH_RETURN_IF_ERROR(m.Done(s, "recording an update id"));
  }
  if (seq > high) {
    {
      Stmt s(m.db,
             "INSERT INTO high_water (ix, iy, robot, high) VALUES (?, ?, ?, ?) "
             "ON CONFLICT (ix, iy, robot) DO UPDATE SET high = excluded.high",
             err, m.path);
      if (!s.ok()) return Unexpected(err);
      s.Bind(1, ix).Bind(2, iy).Bind(3, robot).Bind(4, seq);
      TELEMESH_RETURN_IF_ERROR(m.Done(s, "raising the high-water mark"));
    }
    // Seqs at or below the new high - window are covered by the mark itself.
    Stmt s(m.db, "DELETE FROM applied WHERE ix = ? AND iy = ? AND robot = ? AND seq <= ?", err,
           m.path);
    if (!s.ok()) return Unexpected(err);
    s.Bind(1, ix).Bind(2, iy).Bind(3, robot).Bind(4, seq - window);
    TELEMESH_RETURN_IF_ERROR(m.Done(s, "trimming update ids"));
  }
  TELEMESH_RETURN_IF_ERROR(tx.Commit());
  return ApplyResult::kApplied;
}

Expected<std::vector<NodeVersion>> SqliteMapStore::List(std::int32_t min_ix, std::int32_t min_iy,
                                                        std::int32_t max_ix, std::int32_t max_iy) {
  std::lock_guard lock(impl_->mutex);
  Error err;
  Stmt s(impl_->db,
         "SELECT ix, iy, version, seq FROM nodes WHERE ix BETWEEN ? AND ? AND iy BETWEEN ? AND ? "
         "ORDER BY ix, iy",
         err, impl_->path);
  if (!s.ok()) return Unexpected(err);
  s.Bind(1, min_ix).Bind(2, max_ix).Bind(3, min_iy).Bind(4, max_iy);
  std::vector<NodeVersion> out;
  int rc;
  while ((rc = s.Step()) == SQLITE_ROW) {
    out.push_back({static_cast<std::int32_t>(s.Int(0)), static_cast<std::int32_t>(s.Int(1)),
                   static_cast<std::uint64_t>(s.Int(2)), static_cast<std::uint64_t>(s.Int(3))});
  }
  if (rc != SQLITE_DONE) return Unexpected(impl_->Fail("listing nodes"));
  return out;
}

Expected<Changes> SqliteMapStore::ChangesSince(std::uint64_t seq) {
  std::lock_guard lock(impl_->mutex);
  Error err;
  Changes out;
  // One read transaction, so the list and the sequence agree.
  Impl::Transaction tx(impl_.get());
  TELEMESH_RETURN_IF_ERROR(tx.Begin("BEGIN"));
  {
    Stmt s(impl_->db, "SELECT value FROM counters WHERE name = 'change_seq'", err, impl_->path);
    if (!s.ok()) return Unexpected(err);
    if (s.Step() == SQLITE_ROW) out.seq = static_cast<std::uint64_t>(s.Int(0));
  }
  {
    Stmt s(impl_->db, "SELECT ix, iy, version, seq FROM nodes WHERE seq > ? ORDER BY seq", err,
           impl_->path);
    if (!s.ok()) return Unexpected(err);
    s.Bind(1, static_cast<std::int64_t>(seq));
    int rc;
    while ((rc = s.Step()) == SQLITE_ROW) {
      out.nodes.push_back({static_cast<std::int32_t>(s.Int(0)), static_cast<std::int32_t>(s.Int(1)),
                           static_cast<std::uint64_t>(s.Int(2)),
                           static_cast<std::uint64_t>(s.Int(3))});
    }
    if (rc != SQLITE_DONE) return Unexpected(impl_->Fail("listing changes"));
  }
  TELEMESH_RETURN_IF_ERROR(tx.Commit());
  return out;
}

Status SqliteMapStore::PutRobot(std::uint32_t robot, std::span<const std::uint8_t> state) {
  std::lock_guard lock(impl_->mutex);
  Error err;
  Stmt s(impl_->db, "INSERT OR REPLACE INTO robots (robot, state) VALUES (?, ?)", err, impl_->path);
  if (!s.ok()) return Unexpected(err);
  s.Bind(1, robot).Bind(2, state);
  return impl_->Done(s, "writing a robot");
}

Expected<std::vector<RobotRecord>> SqliteMapStore::Robots() {
  std::lock_guard lock(impl_->mutex);
  Error err;
  Stmt s(impl_->db, "SELECT robot, state FROM robots ORDER BY robot", err, impl_->path);
  if (!s.ok()) return Unexpected(err);
  std::vector<RobotRecord> out;
  int rc;
  while ((rc = s.Step()) == SQLITE_ROW) {
    out.push_back({static_cast<std::uint32_t>(s.Int(0)), s.Blob(1)});
  }
  if (rc != SQLITE_DONE) return Unexpected(impl_->Fail("listing robots"));
  return out;
}

Status SqliteMapStore::PutMeta(std::string_view key, std::string_view value) {
  std::lock_guard lock(impl_->mutex);
  Error err;
  Stmt s(impl_->db, "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", err, impl_->path);
  if (!s.ok()) return Unexpected(err);
  s.Bind(1, key).Bind(2, value);
  return impl_->Done(s, "writing metadata");
}

Expected<std::optional<std::string>> SqliteMapStore::GetMeta(std::string_view key) {
  std::lock_guard lock(impl_->mutex);
  Error err;
  Stmt s(impl_->db, "SELECT value FROM meta WHERE key = ?", err, impl_->path);
  if (!s.ok()) return Unexpected(err);
  s.Bind(1, key);
  const int rc = s.Step();
  if (rc == SQLITE_DONE) return std::optional<std::string>();
  if (rc != SQLITE_ROW) return Unexpected(impl_->Fail("reading metadata"));
  const auto blob = s.Blob(0);
  return std::optional<std::string>(std::string(blob.begin(), blob.end()));
}

}  // namespace telemesh::storage
