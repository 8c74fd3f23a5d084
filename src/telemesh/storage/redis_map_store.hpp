// The map store in one Redis server: the cluster's store, updates applied by one Lua script
// (docs/fleet.md "Cluster").
#pragma once

#include <memory>
#include <string_view>

#include "telemesh/storage/map_store.hpp"
#include "telemesh/storage/redis.hpp"

namespace telemesh::storage {

class RedisMapStore final : public MapStore {
 public:
  // Connects (redis://[user:password@]host:port[/db]); errors name the URL.
  static Expected<std::unique_ptr<RedisMapStore>> Open(std::string_view url,
                                                       const MapStoreOptions& options = {},
                                                       const RedisOptions& redis = {});
  ~RedisMapStore() override;

  Expected<NodeRecord> Get(std::int32_t ix, std::int32_t iy) override;
  Expected<ApplyResult> Apply(std::int32_t ix, std::int32_t iy, std::string_view update_id,
                              std::uint64_t expected_version, std::span<const std::uint8_t> state,
                              std::span<const std::uint8_t> view) override;
  Expected<std::vector<NodeVersion>> List(std::int32_t min_ix, std::int32_t min_iy,
                                          std::int32_t max_ix, std::int32_t max_iy) override;
  Expected<Changes> ChangesSince(std::uint64_t seq) override;
  Status PutRobot(std::uint32_t robot, std::span<const std::uint8_t> state) override;
  Expected<std::vector<RobotRecord>> Robots() override;
  Status PutMeta(std::string_view key, std::string_view value) override;
  Expected<std::optional<std::string>> GetMeta(std::string_view key) override;

 private:
  struct Impl;
  explicit RedisMapStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::storage
