// The part of a reference surface that cameras can see: where a rig cannot look (the sides of a
// person between a front and a back camera, seed 001's gap), no method can be complete, so
// benchmarks report completeness against the whole surface and against its visible part.
#pragma once

#include <span>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::eval {

// One camera's view of the reference: its model, its true pose and the noise-free depth it saw
// (metres along the optical axis, 0 = nothing), in the camera's own (distorted) image.
struct ReferenceView {
  const CameraModel* camera = nullptr;
  Transform3d T_world_cam;
  const DepthImageM* depth = nullptr;
  // Optional per-pixel labels (a body index): when set, only pixels labelled `label` count, so the
  // soles of a person's feet do not pass as visible through the floor just beneath them.
  const BodyIndexImage* labels = nullptr;
  std::uint8_t label = 0;
};

// The triangles of `mesh` whose centroid some view sees: it projects into the image, in front of
// the camera, at a depth within `tolerance_m` of what the view's depth image holds there (and with
// the view's label there, when it has labels).
// Vertices are kept as they are (unused ones included), so the result indexes like the input.
TriangleMesh VisibleSubmesh(const TriangleMesh& mesh, std::span<const ReferenceView> views,
                            float tolerance_m = 0.01f);

}  // namespace telemesh::eval
