// Per-vertex colour from the cameras' colour images: each vertex takes a weighted blend of the
// views that see it — visible by a depth test against the view's own depth image, weighted by the
// angle between the surface normal and the view ray and by the sensor's depth noise (1 / z^2), so
// the most frontal, nearest camera dominates and seams between cameras fade instead of jumping.
// The colour camera may differ from the depth camera (Kinect v2: 1920x1080 with its own lens and
// extrinsics).
#pragma once

#include <span>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::texture {

// One camera as the texture step sees it.
struct ColorView {
  const ColorImage* color = nullptr;  // in the colour camera
  const CameraModel* color_camera = nullptr;
  Transform3d T_world_color;
  const DepthImage* depth = nullptr;   // undistorted depth for the visibility test, or null
  PinholeIntrinsics depth_intrinsics;  // of `depth` (pinhole: it is undistorted)
  Transform3d T_world_depth;
  // Per-channel gain applied to this view's samples (seam blending: per-camera colour correction,
  // see EstimateViewGains in texture.hpp). (1, 1, 1) = as captured.
  Eigen::Vector3f gain = Eigen::Vector3f::Ones();
  // The camera's index in the rig: what TriangleMesh::source_camera stores and which tile of the
  // tiled texture holds it. kNoCamera = its position in the span of views.
  std::uint8_t camera_index = kNoCamera;
};

struct VertexColorConfig {
  float depth_tolerance_m = 0.02f;  // visible if within this of the depth the camera measured
  float min_cos = 0.1f;             // views more grazing than this (about 84 degrees) do not vote
  float angle_power = 2.0f;         // weight = cos^power / z^2
  // Best-view textures (view_texture.hpp): weight of a seam against view quality when each
  // triangle's camera is chosen (a Potts term over the triangles sharing its corners; 0 = every
  // triangle takes its own best view, as seed 000 does).
  float seam_weight = 0.5f;
};

// Fills mesh.colors (and needs mesh.normals: computes them when absent). Vertices no view sees
// get the weighted colour of any view they project into regardless of visibility, or grey.
// Returns the number of vertices that some view saw.
std::size_t ColorVertices(TriangleMesh& mesh, std::span<const ColorView> views,
                          const VertexColorConfig& config, const Parallel& pool);

}  // namespace telemesh::texture
