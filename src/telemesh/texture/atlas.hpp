// Texture atlas baking for export: every triangle gets its own patch of one square atlas, two
// triangles per square cell (split along the diagonal), with a gutter of padding texels around each
// so that bilinear filtering and the first mip levels never mix neighbouring patches. Every texel —
// gutters included, which take the colour of the nearest point of their triangle — is the blend of
// the views that see that surface point, with the visibility test and weights of per-vertex colour
// (vertex_color.hpp), so seams between cameras blend per texel rather than jump per triangle. A
// texel interpolates its triangle's corner projections rather than projecting its own point
// (affine to far below a pixel over a voxel-sized triangle; twice as fast).
#pragma once

#include <span>

#include "telemesh/core/expected.hpp"
#include "telemesh/texture/vertex_color.hpp"

namespace telemesh::texture {

struct AtlasConfig {
  int size_px = 2048;  // the atlas is size_px x size_px
  int gutter_px = 2;   // padding around every patch (2: bilinear plus one mip level)
};

struct AtlasStats {
  int cell_px = 0;              // side of a cell holding two triangles
  std::size_t texels_seen = 0;  // texels of used cells that some view saw
  std::size_t texels_used = 0;  // texels of used cells
};

// Smallest cell side that leaves a patch with legs of at least one texel.
int MinAtlasCell(int gutter_px);

// Replaces the mesh's vertices by three per triangle (positions and normals copied, colours and
// source_camera cleared) with uvs into `atlas` (resized to size_px^2; unused texels black).
// kOutOfRange, naming the sizes, when the triangles do not fit (cells smaller than MinAtlasCell):
// the mesh is then left as it was. Needs normals (computes them when absent).
Expected<AtlasStats> BakeAtlas(TriangleMesh& mesh, std::span<const ColorView> views,
                               const VertexColorConfig& visibility, const AtlasConfig& config,
                               const Parallel& pool, ColorImage& atlas);

}  // namespace telemesh::texture
