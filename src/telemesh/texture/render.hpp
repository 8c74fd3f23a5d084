// Textured (or vertex-coloured) meshes seen from a pinhole view, for judging texture quality
// against a reference image (bench telepresence, tests) and for previews: core's rasterizer
// (core/raster.hpp) finds each pixel's triangle, the pixel's ray gives perspective-correct
// barycentrics. Not a hot path: serial.
#pragma once

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::texture {

// Renders `mesh` seen from a camera with intrinsics `k` (no distortion) at T_world_cam into `color`
// (resized, black where nothing is drawn) and `covered` (255 where a triangle is drawn, else 0).
// Colour per pixel: bilinear from `texture` at the perspective-correct uv when the mesh has uvs and
// a texture is given; else the interpolated vertex colour; else grey. Both faces are drawn;
// triangles are clipped 5 cm in front of the camera.
void RenderMesh(const TriangleMesh& mesh, const ColorImage* texture, const PinholeIntrinsics& k,
                const Transform3d& T_world_cam, ColorImage& color, MaskImage& covered);

}  // namespace telemesh::texture
