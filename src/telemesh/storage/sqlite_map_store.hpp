// The map store in one SQLite file (WAL mode): the embedded default (docs/fleet.md "Cluster").
#pragma once

#include <filesystem>
#include <memory>

#include "telemesh/storage/map_store.hpp"

namespace telemesh::storage {

class SqliteMapStore final : public MapStore {
 public:
  // Opens or creates the file and its schema; errors name the path.
  static Expected<std::unique_ptr<SqliteMapStore>> Open(const std::filesystem::path& path,
                                                        const MapStoreOptions& options = {});
  ~SqliteMapStore() override;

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
  explicit SqliteMapStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::storage
