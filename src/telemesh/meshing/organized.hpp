// The `organized` surface method (seed 001; compare PCL's OrganizedFastMesh): triangulate each
// camera's depth grid directly — two triangles per 2x2 pixel quad, one where a corner is missing —
// dropping edges that run along the line of sight (depth discontinuities, where a surface hides
// another), then merge the cameras' meshes in the world frame.
#pragma once

#include <cstdint>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::meshing {

struct OrganizedConfig {
  int pixel_step = 1;  // triangulate every n-th pixel per axis (2 = a quarter of the triangles)
  // An edge whose angle to the line of sight is below this is a depth discontinuity, not a surface
  // (PCL's shadow test): at 2 m on a Kinect v2 and 10 degrees, a 31 mm step between neighbours.
  float min_edge_angle_deg = 10.0f;
};

// Reusable per-camera buffers.
struct OrganizedScratch {
  std::vector<std::int32_t> vertex_of_pixel;
};

// Appends the triangulated grid of one undistorted depth image (pinhole `intrinsics`) to `mesh`,
// in the frame T_world_cam maps to; only pixels with a non-zero mask value when `mask` is given.
// If `source_camera` is not kNoCamera, the mesh's source_camera attribute records it per vertex.
// Triangles face the camera (counter-clockwise seen from it).
void AppendDepthGridMesh(const DepthImage& depth, const PinholeIntrinsics& intrinsics,
                         const Transform3d& T_world_cam, const MaskImage* mask,
                         const OrganizedConfig& config, std::uint8_t source_camera,
                         TriangleMesh& mesh, OrganizedScratch& scratch);

}  // namespace telemesh::meshing
