#include "telemesh/fleet/export.hpp"

#include <algorithm>
#include <cstdio>

#include <fmt/format.h>

#include "telemesh/codec/map_node.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::fleet {

Expected<MapExport> ExportRegion(storage::MapStore& store, const MapRegion& region) {
  MapExport out;
  TELEMESH_ASSIGN_OR_RETURN(const auto origin, store.GetMeta(kOriginMetaKey));
  if (origin) {
    Eigen::Vector3d o;
    if (std::sscanf(origin->c_str(), "%lf %lf %lf", &o.x(), &o.y(), &o.z()) == 3)
      out.origin_lat_lon_alt = o;
  }
  TELEMESH_ASSIGN_OR_RETURN(const auto list,
                            store.List(region.min_ix, region.min_iy, region.max_ix, region.max_iy));
  codec::MapNode node;
  for (const storage::NodeVersion& v : list) {
    TELEMESH_ASSIGN_OR_RETURN(const storage::NodeRecord r, store.Get(v.ix, v.iy));
    if (r.view.empty()) continue;
    if (auto ok = codec::DecodeMapNode(r.view, node); !ok)
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("map node {}_{}: {}", v.ix, v.iy, ok.error().message));
    if (node.removed) continue;
    if (out.nodes == 0) {
      out.min_ix = out.max_ix = node.ix;
      out.min_iy = out.max_iy = node.iy;
    }
    out.min_ix = std::min(out.min_ix, node.ix), out.max_ix = std::max(out.max_ix, node.ix);
    out.min_iy = std::min(out.min_iy, node.iy), out.max_iy = std::max(out.max_iy, node.iy);
    ++out.nodes;
    const Eigen::Vector3f o(static_cast<float>(node.ix * static_cast<double>(node.size_m)),
                            static_cast<float>(node.iy * static_cast<double>(node.size_m)),
                            static_cast<float>(node.origin_z));
    ColorImage texture;
    if (!node.texture_jpeg.empty()) {
      auto t = io::DecodeJpeg(node.texture_jpeg);
      if (!t)
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("map node {}_{}: texture: {}", v.ix, v.iy, t.error().message));
      texture = std::move(*t);
    }
    const auto base = static_cast<std::uint32_t>(out.ground.positions.size());
    for (std::size_t i = 0; i + 4 < node.vertices.size(); i += 5) {
      out.ground.positions.push_back(
          o + Eigen::Vector3f(node.vertices[i], node.vertices[i + 1], node.vertices[i + 2]));
      Rgb8 c{128, 128, 128};
      if (!texture.empty()) {
        const int x =
            std::clamp(static_cast<int>(node.vertices[i + 3] * static_cast<float>(texture.width())),
                       0, texture.width() - 1);
        const int y = std::clamp(
            static_cast<int>(node.vertices[i + 4] * static_cast<float>(texture.height())), 0,
            texture.height() - 1);
        c = texture(x, y);
      }
      out.ground.colors.push_back(c);
    }
    for (std::size_t i = 0; i + 2 < node.indices.size(); i += 3)
      out.ground.triangles.push_back(
          {base + node.indices[i], base + node.indices[i + 1], base + node.indices[i + 2]});
    for (std::size_t i = 0; i + 2 < node.point_xyz.size(); i += 3) {
      out.points.positions.push_back(
          o + Eigen::Vector3f(node.point_xyz[i], node.point_xyz[i + 1], node.point_xyz[i + 2]));
      out.points.colors.push_back(
          {node.point_rgb[i], node.point_rgb[i + 1], node.point_rgb[i + 2]});
    }
  }
  return out;
}

}  // namespace telemesh::fleet
