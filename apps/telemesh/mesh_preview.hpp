// A picture of a mesh for people: shaded views from several sides in one image (orthographic,
// z-buffered by core/raster.hpp, Lambert shading; vertex colours when the mesh has them).
#pragma once

#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::app {

// `views` views around the `up` axis through the centre of the mesh's bounding box, each `size`
// pixels square, side by side. Use up = (0, 0, 1) for the simulator's world and (0, -1, 0) for a
// camera frame.
ColorImage RenderMeshPreview(const TriangleMesh& mesh, const Eigen::Vector3f& up, int views = 3,
                             int size = 400);

}  // namespace telemesh::app
