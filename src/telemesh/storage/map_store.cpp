#include "telemesh/storage/map_store.hpp"

#include <charconv>

#include "telemesh/storage/redis_map_store.hpp"
#include "telemesh/storage/sqlite_map_store.hpp"

namespace telemesh::storage {

bool ParseUpdateId(std::string_view id, std::uint32_t& robot, std::uint64_t& seq) {
  const size_t colon = id.find(':');
  if (colon == std::string_view::npos || colon == 0 || colon + 1 == id.size()) return false;
  const char* end = id.data() + colon;
  auto r = std::from_chars(id.data(), end, robot);
  if (r.ec != std::errc() || r.ptr != end) return false;
  end = id.data() + id.size();
  auto s = std::from_chars(id.data() + colon + 1, end, seq);
  return s.ec == std::errc() && s.ptr == end;
}

Expected<std::unique_ptr<MapStore>> OpenMapStore(std::string_view url_or_path,
                                                 const MapStoreOptions& options) {
  if (url_or_path.substr(0, 8) == "redis://") {
    TELEMESH_ASSIGN_OR_RETURN(auto store, RedisMapStore::Open(url_or_path, options));
    return std::unique_ptr<MapStore>(std::move(store));
  }
  TELEMESH_ASSIGN_OR_RETURN(auto store,
                            SqliteMapStore::Open(std::filesystem::path(url_or_path), options));
  return std::unique_ptr<MapStore>(std::move(store));
}

}  // namespace telemesh::storage
