#include "telemesh/fleet/types.hpp"

#include <cmath>

namespace telemesh::fleet {

NodeKey NodeKeyAt(double x, double y, double size_m) {
  return {static_cast<std::int32_t>(std::floor(x / size_m)),
          static_cast<std::int32_t>(std::floor(y / size_m))};
}

Eigen::Vector2d NodeOrigin(NodeKey key, double size_m) {
  return {key.ix * size_m, key.iy * size_m};
}

Eigen::Vector2d NodeCentre(NodeKey key, double size_m) {
  return NodeOrigin(key, size_m) + Eigen::Vector2d::Constant(0.5 * size_m);
}

std::string NodeName(NodeKey key) { return std::to_string(key.ix) + "_" + std::to_string(key.iy); }

std::string ScanName(ScanId id) { return std::to_string(id.robot) + ":" + std::to_string(id.seq); }

}  // namespace telemesh::fleet
