// The fleet's message broker: bounded streams read by consumer groups with at-least-once delivery
// (docs/fleet.md "Cluster"). `RedisBroker` runs on Redis Streams; `MemoryBroker` is the same
// semantics in one process. Payloads are opaque bytes.
//
// Delivery: Read hands each new entry of a stream to one consumer of the group and keeps it pending
// (with a delivery count and the time of its last delivery) until Ack. Claim moves entries pending
// longer than an idle time to another consumer (a dead worker's scans reach a live one) and counts
// one more delivery; DeadLetter moves an entry that keeps failing to "<stream>:dead" and acks it.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/storage/redis.hpp"

namespace telemesh::fleet {

struct StreamEntry {
  std::string stream;
  std::string id;  // "<ms>-<n>", increasing within a stream
  std::vector<std::uint8_t> payload;
  std::uint64_t deliveries = 1;  // times handed to a consumer, this one included
  // The entry's other fields (a dead letter's reason, source_stream, source_id, deliveries).
  std::vector<std::pair<std::string, std::string>> fields;
};

struct StreamLag {
  std::uint64_t length = 0;       // entries in the stream now
  std::uint64_t undelivered = 0;  // entries not yet handed to any consumer of the group
  std::uint64_t pending = 0;      // delivered but not acknowledged
  std::uint64_t total() const { return undelivered + pending; }
};

// A dead letter, as Read returns it from "<stream>:dead": what failed and why.
struct DeadLetterFields {
  std::string reason, source_stream, source_id;
  std::uint64_t deliveries = 0;
};
// Reads the fields DeadLetter wrote; kCorrupt when the payload is not a dead letter.
Expected<DeadLetterFields> ParseDeadLetter(const StreamEntry& dead);

// One object is one connection (RedisBroker: not thread-safe, one per thread); MemoryBroker is
// thread-safe and shared by the threads of one process.
class Broker {
 public:
  virtual ~Broker() = default;

  // Appends an entry and trims the stream to about `maxlen` entries (0: no bound). Returns its id.
  virtual Expected<std::string> Publish(std::string_view stream,
                                        std::span<const std::uint8_t> payload,
                                        std::size_t maxlen) = 0;
  // Creates the group (reading from the stream's start) and the stream if absent; an existing
  // group is fine.
  virtual Status EnsureGroup(std::string_view stream, std::string_view group) = 0;
  // Up to `count` entries per stream not yet delivered to the group, from `streams`; waits up to
  // `block_ms` for one when there are none (0: does not wait). Empty on timeout.
  virtual Expected<std::vector<StreamEntry>> Read(std::string_view group, std::string_view consumer,
                                                  std::span<const std::string> streams,
                                                  std::size_t count, int block_ms) = 0;
  virtual Status Ack(std::string_view stream, std::string_view group, std::string_view id) = 0;
  // Up to `count` entries of the group pending for at least `min_idle_ms`, now `consumer`'s, each
  // with its delivery count raised by one. Entries trimmed from the stream are dropped from the
  // pending list and not returned.
  virtual Expected<std::vector<StreamEntry>> Claim(std::string_view stream, std::string_view group,
                                                   std::string_view consumer, int min_idle_ms,
                                                   std::size_t count) = 0;
  // Appends {reason, the source stream and id, deliveries, payload} to "<stream>:dead", then acks
  // the entry in `group`.
  virtual Status DeadLetter(std::string_view group, const StreamEntry& entry,
                            std::string_view reason) = 0;
  virtual Expected<StreamLag> Lag(std::string_view stream, std::string_view group) = 0;
};

struct RedisBrokerOptions {
  storage::RedisOptions redis;
  std::size_t dead_maxlen = 10000;  // bound of each "<stream>:dead"
};

class RedisBroker final : public Broker {
 public:
  // redis://[user:password@]host:port[/db]; errors name the URL (password hidden).
  static Expected<std::unique_ptr<RedisBroker>> Connect(std::string_view url,
                                                        const RedisBrokerOptions& options = {});
  ~RedisBroker() override;

  Expected<std::string> Publish(std::string_view stream, std::span<const std::uint8_t> payload,
                                std::size_t maxlen) override;
  Status EnsureGroup(std::string_view stream, std::string_view group) override;
  Expected<std::vector<StreamEntry>> Read(std::string_view group, std::string_view consumer,
                                          std::span<const std::string> streams, std::size_t count,
                                          int block_ms) override;
  Status Ack(std::string_view stream, std::string_view group, std::string_view id) override;
  Expected<std::vector<StreamEntry>> Claim(std::string_view stream, std::string_view group,
                                           std::string_view consumer, int min_idle_ms,
                                           std::size_t count) override;
  Status DeadLetter(std::string_view group, const StreamEntry& entry,
                    std::string_view reason) override;
  Expected<StreamLag> Lag(std::string_view stream, std::string_view group) override;

  std::uint64_t reconnects() const;

 private:
  struct Impl;
  explicit RedisBroker(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

class MemoryBroker final : public Broker {
 public:
  MemoryBroker();
  ~MemoryBroker() override;

  Expected<std::string> Publish(std::string_view stream, std::span<const std::uint8_t> payload,
                                std::size_t maxlen) override;
  Status EnsureGroup(std::string_view stream, std::string_view group) override;
  Expected<std::vector<StreamEntry>> Read(std::string_view group, std::string_view consumer,
                                          std::span<const std::string> streams, std::size_t count,
                                          int block_ms) override;
  Status Ack(std::string_view stream, std::string_view group, std::string_view id) override;
  Expected<std::vector<StreamEntry>> Claim(std::string_view stream, std::string_view group,
                                           std::string_view consumer, int min_idle_ms,
                                           std::size_t count) override;
  Status DeadLetter(std::string_view group, const StreamEntry& entry,
                    std::string_view reason) override;
  Expected<StreamLag> Lag(std::string_view stream, std::string_view group) override;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace telemesh::fleet
