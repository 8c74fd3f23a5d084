// What the RGB-D tracker aligns a frame against: the surface seen from a reference camera, as
// organized images in that camera's frame. The map's raycast produces it from a pose; for
// frame-to-frame tracking ModelViewFromFrame builds it from the previous frame.
#pragma once

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::tracking {

// Pixel (x, y) of the grid `intrinsics` describes sees points(x, y) (camera frame of the reference
// pose, metres) with unit normal normals(x, y) facing the camera; both NaN where there is no
// surface. intensity is 0..1 at the same pixels, or empty when there is no colour. The three
// images have intrinsics.width x intrinsics.height pixels.
struct ModelView {
  Transform3d T_world_ref;
  PinholeIntrinsics intrinsics;
  Image<Eigen::Vector3f> points;
  Image<Eigen::Vector3f> normals;
  Image<float> intensity;

  bool has_intensity() const { return !intensity.empty(); }
};

// Grey level 0..1 of an 8-bit RGB pixel (ITU-R BT.601 luma weights).
inline float Intensity(const Rgb8& c) {
  return (0.299f * c.r + 0.587f * c.g + 0.114f * c.b) * (1.0f / 255.0f);
}

// Fills `out` (buffers reused) from an undistorted depth image in metres (0 = none) taken at
// T_world_ref with intrinsics K: points by back-projection, normals from the depth grid's
// neighbours normal_radius_px away (preprocess::GridNormal's rule on that spacing; pixels without a
// normal get no point either), and intensity from `color` when it is registered to depth (same
// size), else empty.
// Preconditions: depth_m is K.width x K.height.
void ModelViewFromFrame(ImageView<const float> depth_m, ImageView<const Rgb8> color,
                        const PinholeIntrinsics& K, const Transform3d& T_world_ref,
                        const Parallel& pool, ModelView& out, int normal_radius_px = 2);
// The same, returning a new view (serial).
ModelView ModelViewFromFrame(const DepthImageM& depth_m, const ColorImage& color,
                             const PinholeIntrinsics& K, const Transform3d& T_world_ref);

}  // namespace telemesh::tracking
