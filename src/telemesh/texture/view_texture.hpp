// Texture from the cameras' own colour images (seed 000 §2.5): each triangle takes the one camera
// that sees all three corners best, its UVs point into that camera's colour image, and the texture
// is the cameras' images tiled into one. Because the UVs are only a projection, a receiver that
// knows the cameras can recompute them from the camera index each vertex carries (seed 002
// Algorithm 1), so the sender need not send them.
//
// Tiled layout (docs/formats.md): camera k of the rig fills tile (k % columns, k / columns) of a
// grid of columns = ceil(sqrt(n)) by rows = ceil(n / columns) tiles, each as large as the largest
// colour image; a smaller image sits at its tile's top-left; tiles of absent cameras are black.
#pragma once

#include <span>
#include <vector>

#include "telemesh/core/frame.hpp"
#include "telemesh/texture/vertex_color.hpp"

namespace telemesh::texture {

struct TileLayout {
  int tile_width = 0, tile_height = 0;
  int columns = 0, rows = 0;
  int width() const { return tile_width * columns; }
  int height() const { return tile_height * rows; }
};
// The layout for colour images of these sizes (index = camera index). Empty for no cameras.
TileLayout MakeTileLayout(std::span<const PinholeIntrinsics> color_intrinsics);

// A camera as the receiver knows it: the colour lens and where it is.
struct UvCamera {
  CameraModel color_camera;
  Transform3d T_world_color;
};
// The rig's colour cameras in the world frame (index = the rig's sensor index).
std::vector<UvCamera> UvCamerasFromRig(const Rig& rig,
                                       const Transform3d& T_world_rig = Transform3d::Identity());

// UV in the tiled texture of world point p seen by camera `index` (seed 002 Algorithm 1 with the
// lens distortion and the tile offset): the projected pixel, clamped into the image, over the
// texture size. Pixel centres at integers, so pixel (x, y) is at ((x + 0.5) / W, (y + 0.5) / H).
Eigen::Vector2f ViewUv(const UvCamera& camera, std::size_t index, const TileLayout& layout,
                       const Eigen::Vector3f& p_world);

// Receiver side: recomputes mesh.uvs from mesh.source_camera and the cameras. Vertices with
// kNoCamera get (0, 0). kInvalidArgument naming the vertex and value for a camera index out of
// range, or when source_camera is not one per vertex.
Status ComputeReceiverUvs(TriangleMesh& mesh, std::span<const UvCamera> cameras);

struct ViewTextureStats {
  std::size_t triangles_seen = 0;  // triangles some camera sees at all three corners
  std::size_t vertices_added = 0;  // by splitting vertices shared by triangles of different cameras
  std::size_t triangles_per_camera[8] = {};  // the first eight cameras' shares
};

// Sender side: picks each triangle's camera (all three corners pass the depth test of
// VertexColorConfig; score cos^2 of the face normal to the ray over distance^2 at the centroid; a
// triangle no camera sees whole takes the best camera it projects into), splits vertices, sets
// mesh.uvs and mesh.source_camera (= ColorView::camera_index), clears mesh.colors, and fills
// `texture` with the tiled images, each multiplied by its view's gain. Views with camera_index
// kNoCamera take their position in `views`. `layout` must be the receiver's (MakeTileLayout of the
// rig's colour cameras); an empty layout is made from the views. Needs normals (computes them when
// absent). Precondition: every camera index has a tile in `layout`.
ViewTextureStats TextureFromViews(TriangleMesh& mesh, std::span<const ColorView> views,
                                  const TileLayout& layout, const VertexColorConfig& config,
                                  const Parallel& pool, ColorImage& texture);

}  // namespace telemesh::texture
