// A region of the fleet map as one mesh and one point cloud (`telemesh fleet export`, and the
// files `fleet run --out` writes): every node's ground mesh, coloured per vertex from its texture,
// and its coloured non-ground points, in the map's local east-north-up frame (metres; the GPS
// origin is the store's metadata "origin_lat_lon_alt").
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/storage/map_store.hpp"

namespace telemesh::fleet {

struct MapRegion {
  std::int32_t min_ix = INT32_MIN, min_iy = INT32_MIN, max_ix = INT32_MAX, max_iy = INT32_MAX;
};

struct MapExport {
  TriangleMesh ground;  // positions in ENU metres, per-vertex colours
  PointCloud points;    // coloured non-ground points in ENU metres
  std::size_t nodes = 0;
  std::int32_t min_ix = 0, min_iy = 0, max_ix = 0, max_iy = 0;  // of the exported nodes
  std::optional<Eigen::Vector3d> origin_lat_lon_alt;            // from the store, when recorded
};

// kCorrupt (naming the node) when a stored view does not decode.
Expected<MapExport> ExportRegion(storage::MapStore& store, const MapRegion& region = {});

// The store's metadata key for the GPS origin ("lat lon alt" in degrees and metres).
inline constexpr const char* kOriginMetaKey = "origin_lat_lon_alt";

}  // namespace telemesh::fleet
