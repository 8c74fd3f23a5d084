// Terrain reconstruction per map node (docs/fleet.md, "Terrain nodes"): a segmented scan in world
// (ENU) coordinates updates the nodes it touches. Ground points go into a height field per node
// (a robust mean height per cell), meshed over the observed cells only and textured from above by
// projecting the cells into the robot cameras (keep-best: the nearest unoccluded camera wins).
// Non-ground points are coloured from the cameras (grey where none sees them) and kept one per
// voxel, capped per node. Each node has a state (what the next scan merges into; an opaque,
// versioned blob for the map store) and a view (the "TMND" payload, codec/map_node.hpp).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/codec/map_node.hpp"
#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/fleet/types.hpp"

namespace telemesh::fleet {

struct TerrainConfig {
  double node_size_m = kDefaultNodeSizeM;
  double cell_m = 0.25;     // height-field cell (rounded so that cells tile the node)
  int min_cell_points = 2;  // a cell is observed (meshed) from this many ground points
  float outlier_m = 0.15f;  // a ground point this far from its cell's mean (or 3 sigma) is dropped
  int texture_px = 256;     // texture side (about 5 cm per pixel on a 12.7 m node)
  double max_texture_range_m = 25;  // cameras farther than this from a cell do not texture it
  double point_voxel_m = 0.10;      // non-ground points: one per voxel
  std::uint32_t max_node_points = 20000;
  int jpeg_quality = 80;
};

// One camera image of the frame: pixels, model and pose in the world.
struct TerrainCamera {
  const CameraModel* model = nullptr;
  Transform3d T_world_cam;
  ImageView<const Rgb8> image;
};

// One segmented scan: world positions with a ground flag per point (1 ground, 0 not), and the
// frame's cameras.
struct TerrainScan {
  std::span<const Eigen::Vector3f> points_world;
  std::span<const std::uint8_t> ground;
  std::span<const TerrainCamera> cameras;
};

struct TerrainNodeStats {
  std::uint32_t observed_cells = 0, vertices = 0, triangles = 0, points = 0;
  std::uint32_t coloured_points = 0, textured_px = 0;
};

// Keeps the nodes in memory (those scans touched and those loaded from states). Thread-safety:
// one call at a time; AddScan runs on the calling thread and reuses its buffers.
class TerrainBuilder {
 public:
  explicit TerrainBuilder(const TerrainConfig& config = {});
  ~TerrainBuilder();
  TerrainBuilder(TerrainBuilder&&) noexcept;
  TerrainBuilder& operator=(TerrainBuilder&&) noexcept;

  const TerrainConfig& config() const { return config_; }
  int cells_per_side() const { return cells_; }

  // Merges one scan; `dirty` gets the nodes it changed, sorted. kInvalidArgument when the ground
  // flags do not match the points or a camera lacks its model or image.
  Status AddScan(const TerrainScan& scan, std::vector<NodeKey>& dirty);

  bool HasNode(NodeKey key) const;
  std::vector<NodeKey> Nodes() const;  // sorted
  TerrainNodeStats Stats(NodeKey key) const;
  // Per texel of the node's texture (row 0 north): 0 where no camera has seen it, else the
  // quality it was taken at (higher: a nearer camera). Empty for an unknown node.
  std::vector<std::uint8_t> TexelQuality(NodeKey key) const;

  // The node's view: mesh over the observed cells, texture (JPEG), coloured points, node-local.
  // kNotFound for a node the builder does not hold.
  Status BuildView(NodeKey key, codec::MapNode& out);
  // The "TMND" payload of BuildView with `node_version`.
  Status WriteView(NodeKey key, std::uint64_t node_version, std::vector<std::uint8_t>& out);

  // The node's state as a versioned blob (zlib inside), and back: LoadState replaces or adds the
  // node. It refuses a blob of another version or made with another cell size, texture size,
  // node size or voxel (errors name the field and value).
  Status SaveState(NodeKey key, std::vector<std::uint8_t>& out) const;
  Status LoadState(std::span<const std::uint8_t> state);
  void DropNode(NodeKey key);

 private:
  struct Node;
  struct Scratch;
  Node& NodeFor(NodeKey key, double z_hint);
  TerrainConfig config_;
  int cells_ = 0;
  double cell_m_ = 0;
  std::map<NodeKey, std::unique_ptr<Node>> nodes_;
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace telemesh::fleet
