// A small z-buffered rasterizer of textured (or vertex-coloured) meshes into a pinhole view, for
// judging texture quality against a reference image (bench telepresence, tests) and for previews.
// Not a hot path: serial over triangles, parallel over nothing.
#pragma once

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::texture {

// Renders `mesh` seen from a camera with intrinsics `k` (no distortion) at T_world_cam into `color`
// (resized, black where nothing is drawn) and `covered` (255 where a triangle is drawn, else 0).
// Colour per pixel: bilinear from `texture` at the perspective-correct uv when the mesh has uvs and
// a texture is given; else the interpolated vertex colour; else grey. Both faces are drawn.
void RenderMesh(const TriangleMesh& mesh, const ColorImage* texture, const PinholeIntrinsics& k,
                const Transform3d& T_world_cam, ColorImage& color, MaskImage& covered);

}  // namespace telemesh::texture
