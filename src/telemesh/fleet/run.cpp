// The whole fleet in one process: threads for the robots and the workers, one in-process broker
// (or a Redis connection per thread) and one map store.
#include "telemesh/fleet/run.hpp"

#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>

#include <fmt/format.h>

namespace telemesh::fleet {

namespace {

using RunClock = std::chrono::steady_clock;

void Add(WorkerStats& sum, const WorkerStats& s) {
  sum.scans += s.scans;
  sum.ends += s.ends;
  sum.dead_letters += s.dead_letters;
  sum.claimed += s.claimed;
  sum.nodes_applied += s.nodes_applied;
  sum.already_applied += s.already_applied;
  sum.conflicts += s.conflicts;
  sum.views += s.views;
  sum.view_bytes += s.view_bytes;
  sum.process_ms += s.process_ms;
  sum.store_ms += s.store_ms;
}

struct Shared {
  std::mutex mutex;
  Status error;  // the first error of any thread
  void Fail(const Error& e) {
    const std::lock_guard lock(mutex);
    if (error) error = Status(Unexpected(e));
  }
  bool failed() {
    const std::lock_guard lock(mutex);
    return !error;
  }
};

}  // namespace

Expected<FleetRunStats> RunFleet(const FleetRunConfig& config, const Parallel& pool) {
  if (config.sources.empty())
    return MakeError(ErrorCode::kInvalidArgument, "fleet run: no robot sources");
  if (config.segment_workers < 1 || config.reconstruct_workers < 1)
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fleet run: {} segmentation and {} reconstruction workers (at "
                                 "least one of each)",
                                 config.segment_workers, config.reconstruct_workers));
  TELEMESH_ASSIGN_OR_RETURN(std::unique_ptr<storage::MapStore> store,
                            storage::OpenMapStore(config.store));
  MemoryBroker memory;
  const auto connect = [&]() -> Expected<std::unique_ptr<Broker>> {
    if (config.broker.empty()) return std::unique_ptr<Broker>();  // the shared in-process one
    TELEMESH_ASSIGN_OR_RETURN(auto redis, RedisBroker::Connect(config.broker));
    return std::unique_ptr<Broker>(std::move(redis));
  };
  const auto broker_of = [&](std::unique_ptr<Broker>& own) -> Broker& {
    return own ? *own : static_cast<Broker&>(memory);
  };

  std::vector<std::unique_ptr<RobotSource>> sources;
  for (const std::string& uri : config.sources) {
    TELEMESH_ASSIGN_OR_RETURN(auto s, OpenRobotSource(uri, config.source_options, pool));
    sources.push_back(std::move(s));
  }

  Shared shared;
  FleetRunStats stats;
  stats.robots.resize(sources.size());
  std::atomic<int> robots_running{static_cast<int>(sources.size())};
  std::atomic<bool> stop_robots{false}, stop_workers{false};
  const auto t0 = RunClock::now();

  std::vector<std::thread> robot_threads;
  for (std::size_t r = 0; r < sources.size(); ++r) {
    robot_threads.emplace_back([&, r] {
      auto own = connect();
      if (!own) {
        shared.Fail(own.error());
        --robots_running;
        return;
      }
      auto client = RobotClient::Create(*sources[r], broker_of(*own), *store, config.robot);
      if (!client) {
        shared.Fail(client.error());
        --robots_running;
        return;
      }
      while (!stop_robots && !shared.failed()) {
        auto more = (*client)->Step();
        if (!more) {
          shared.Fail(more.error());
          break;
        }
        if (!*more) break;
      }
      if (stop_robots) {
        // Stopped early: the end of stream still goes out, so the map gets its last views.
        std::vector<std::uint8_t> end;
        WriteEndOfStream((*client)->robot(), (*client)->stats().frames, end);
        (void)broker_of(*own).Publish(IngestStream((*client)->robot()), end, config.robot.maxlen);
      }
      stats.robots[r] = (*client)->stats();
      --robots_running;
    });
  }

  struct WorkerSlot {
    WorkerRole role;
    std::unique_ptr<Broker> own;
    std::unique_ptr<Worker> worker;
  };
  std::vector<WorkerSlot> slots;
  for (int i = 0; i < config.segment_workers + config.reconstruct_workers; ++i) {
    WorkerSlot slot;
    slot.role = i < config.segment_workers ? WorkerRole::kSegment : WorkerRole::kReconstruct;
    TELEMESH_ASSIGN_OR_RETURN(slot.own, connect());
    WorkerConfig wc = config.worker;
    wc.role = slot.role;
    wc.consumer =
        fmt::format("{}-{}", slot.role == WorkerRole::kSegment ? "segment" : "reconstruct", i);
    wc.block_ms = std::min(wc.block_ms, 100);
    wc.robots_every_ms = std::min(wc.robots_every_ms, 200);
    slot.worker = std::make_unique<Worker>(wc, broker_of(slot.own), *store);
    slots.push_back(std::move(slot));
  }
  std::vector<std::thread> worker_threads;
  for (WorkerSlot& slot : slots) {
    worker_threads.emplace_back([&] {
      while (!stop_workers && !shared.failed()) {
        auto n = slot.worker->Poll();
        if (!n) shared.Fail(n.error());
      }
    });
  }

  // Supervise: progress, the time limit, then drain.
  TELEMESH_ASSIGN_OR_RETURN(std::unique_ptr<Broker> supervisor_own, connect());
  Broker& supervisor = broker_of(supervisor_own);
  auto last_progress = RunClock::now();
  RunClock::time_point drained_since{};
  bool draining = false;
  auto drain_start = RunClock::now();
  while (!shared.failed()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const double elapsed = std::chrono::duration<double>(RunClock::now() - t0).count();
    if (config.seconds > 0 && elapsed >= config.seconds) stop_robots = true;
    const bool robots_done = robots_running == 0;
    if (robots_done && !draining) {
      draining = true;
      drain_start = RunClock::now();
    }
    // The backlog of both groups over every robot's streams (through the supervisor's own
    // connection: a worker's is busy with its reads).
    std::uint64_t lag = 0;
    auto robots = store->Robots();
    if (robots) {
      for (const storage::RobotRecord& r : *robots) {
        auto a = supervisor.Lag(IngestStream(r.robot), kSegmentGroup);
        auto s = supervisor.Lag(SegmentedStream(r.robot), kReconstructGroup);
        if (a) lag += a->total();
        if (s) lag += s->total();
      }
    }
    stats.max_lag = std::max(stats.max_lag, lag);
    stats.final_lag = lag;
    if (config.progress && RunClock::now() - last_progress >= std::chrono::seconds(1)) {
      last_progress = RunClock::now();
      config.progress(fmt::format("fleet run: {:.0f} s, {} robot(s) running, backlog {} entries",
                                  elapsed, robots_running.load(), lag));
    }
    if (draining) {
      if (lag == 0) {
        if (drained_since == RunClock::time_point{}) drained_since = RunClock::now();
        // Lag counts acknowledged work; a short quiet period lets the last ends pass both groups.
        if (RunClock::now() - drained_since > std::chrono::milliseconds(500)) break;
      } else {
        drained_since = {};
      }
      if (RunClock::now() - drain_start > std::chrono::seconds(60)) break;
    }
  }
  stop_robots = true;
  for (std::thread& t : robot_threads) t.join();
  stop_workers = true;
  for (std::thread& t : worker_threads) t.join();
  TELEMESH_RETURN_IF_ERROR(shared.error);
  for (WorkerSlot& slot : slots)
    Add(slot.role == WorkerRole::kSegment ? stats.segment : stats.reconstruct,
        slot.worker->stats());
  stats.wall_s = std::chrono::duration<double>(RunClock::now() - t0).count();
  TELEMESH_ASSIGN_OR_RETURN(const auto all,
                            store->List(INT32_MIN, INT32_MIN, INT32_MAX, INT32_MAX));
  stats.nodes = all.size();
  return stats;
}

}  // namespace telemesh::fleet
