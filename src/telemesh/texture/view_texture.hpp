// Texture from the cameras' own colour images (seed 000 §2.5): each triangle takes the one camera
// that sees all three corners best, its UVs point into that camera's colour image, and the texture
// is the cameras' images tiled into one. Because the UVs are only a projection, a receiver that
// knows the cameras can recompute them from the camera index each vertex carries (seed 002
// Algorithm 1), so the sender need not send them.
//
// Tiled layout (docs/formats.md): camera k of the rig fills tile (k % columns, k / columns) of a
// grid of columns = ceil(sqrt(n)) by rows = ceil(n / columns) tiles, each as large as the largest
// colour image; a smaller image sits at its tile's top-left. Each tile holds only the crop of its
// camera's image that the mesh's UVs reach (ViewTextureStats::crops); the rest of the tile, and
// the tiles of absent cameras, are black.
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

// Pixels [x0, x1) x [y0, y1) of an image.
struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x1 <= x0 || y1 <= y0; }
  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
  friend bool operator==(const PixelRect&, const PixelRect&) = default;
};

// How far a crop reaches past the bilinear taps of its vertices' pixels.
inline constexpr int kCropPadding = 1;

// The part of camera `camera`'s colour image (in that image's pixels, not the texture's) that the
// tiled texture holds: the bounding box of the bilinear taps (floor(x) .. floor(x) + 1 per axis)
// of every vertex textured from it, at the UV's texel position (u W - 0.5 - tile x, likewise y),
// grown by kCropPadding and clipped to the image. Every point of its triangles samples inside it.
struct TextureCrop {
  std::uint8_t camera = kNoCamera;
  PixelRect rect;  // empty when no triangle uses the camera
};

struct ViewTextureStats {
  std::size_t triangles_seen = 0;  // triangles some camera sees at all three corners
  std::size_t vertices_added = 0;  // by splitting vertices shared by triangles of different cameras
  std::size_t triangles_per_camera[8] = {};  // the first eight cameras' shares
  std::vector<TextureCrop> crops;            // one per view, in the order of the views
};

// Where each crop lies in the tiled texture, in the texture's pixels at 1/factor resolution (factor
// 1, 2, 4, ...): the crop's rect offset by its camera's tile, then divided by `factor` (outward, so
// the scaled rect covers the whole crop). Empty crops give empty rects.
void CropRectsInTexture(std::span<const TextureCrop> crops, const TileLayout& layout, int factor,
                        std::vector<PixelRect>& rects);

// The views texture at 1/factor resolution for a smaller stream: `out` is ceil(W / factor) x
// ceil(H / factor), black but inside `rects` (CropRectsInTexture at that factor), where each texel
// is the mean of its factor x factor block (clipped at the texture's edge). The mesh's UVs stay
// valid: a UV is a fraction of the texture's size, and the block mean sits where the texel centre
// maps to. Reuses `out`'s allocation.
void DownsampleTexture(const ColorImage& texture, int factor, std::span<const PixelRect> rects,
                       ColorImage& out);

// Buffers TextureFromViews reuses from call to call, so that a live loop allocates nothing once
// they have grown. One per caller; not shared between concurrent calls.
struct ViewTextureScratch {
  std::vector<std::uint8_t> seen;    // per vertex and view: 1 visible, 2 only in the image, 0
  std::vector<std::uint8_t> choice;  // per triangle: index into the views
  std::vector<float> scores;         // per triangle and view (seam smoothing)
  std::vector<std::uint32_t> start, around, open;  // triangles around each vertex (smoothing)
  std::vector<std::int32_t> remap;                 // per vertex and view: the split vertex, or -1
  std::vector<std::uint32_t> origin;               // per split vertex: the input vertex
  std::vector<std::uint8_t> origin_view;
  std::vector<Eigen::Vector3f> positions, normals;  // swapped with the mesh's
  std::vector<std::int32_t> tile_view;              // per tile: index into the views, or -1
  // The texture this scratch wrote last (its pixels' address and size) and each tile's crop in it:
  // a texture that comes back unchanged is black outside those crops, so only they are cleared.
  const void* last_texture = nullptr;
  int last_width = 0, last_height = 0;
  std::vector<PixelRect> last_tile_crop;  // per tile, in the tile's pixels
};

// Sender side: picks each triangle's camera (all three corners pass the depth test of
// VertexColorConfig; score cos^2 of the face normal to the ray over distance^2 at the centroid; a
// triangle no camera sees whole takes the best camera it projects into), splits vertices, sets
// mesh.uvs and mesh.source_camera (= ColorView::camera_index), clears mesh.colors, and fills
// `texture` with the tiled images, each multiplied by its view's gain. Views with camera_index
// kNoCamera take their position in `views`. `layout` must be the receiver's (MakeTileLayout of the
// rig's colour cameras); an empty layout is made from the views. Needs normals (computes them when
// absent). Precondition: every camera index has a tile in `layout`. Only each view's crop
// (ViewTextureStats::crops) is copied; `texture` keeps its allocation when it is large enough.
// With the same scratch, a `texture` that comes back exactly as the last call left it is cleared
// only where last frame's crops were: callers must not draw into it between calls (or pass
// another image, which is then rewritten whole).
ViewTextureStats TextureFromViews(TriangleMesh& mesh, std::span<const ColorView> views,
                                  const TileLayout& layout, const VertexColorConfig& config,
                                  const Parallel& pool, ColorImage& texture,
                                  ViewTextureScratch& scratch);
// The same with buffers of its own.
ViewTextureStats TextureFromViews(TriangleMesh& mesh, std::span<const ColorView> views,
                                  const TileLayout& layout, const VertexColorConfig& config,
                                  const Parallel& pool, ColorImage& texture);

}  // namespace telemesh::texture
