// Camera models: pinhole intrinsics with OpenCV-style Brown–Conrady distortion (radial k1..k6 in
// the rational form, tangential p1 p2). Pixel centres sit at integer coordinates (OpenCV's
// convention): the top-left pixel's centre is (0, 0). Depth is z along the optical axis, not the
// length of the ray.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh {

struct PinholeIntrinsics {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0;  // focal lengths in pixels
  double cx = 0, cy = 0;  // principal point in pixels

  // From a horizontal and vertical field of view in degrees, principal point at the image centre.
  static PinholeIntrinsics FromFov(int width, int height, double hfov_deg, double vfov_deg);
  // Every field finite, sizes and focal lengths positive; the error names the field and value.
  Status Validate() const;
};

// OpenCV's distortion coefficients in OpenCV's order (k1 k2 p1 p2 k3 k4 k5 k6). All zero = no
// distortion.
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0, k4 = 0, k5 = 0, k6 = 0;
  bool IsZero() const {
    return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0 && k4 == 0 && k5 == 0 && k6 == 0;
  }
  friend bool operator==(const Distortion&, const Distortion&) = default;
};

struct CameraModel {
  PinholeIntrinsics intrinsics;
  Distortion distortion;

  // Normalized image coordinates (x/z, y/z) -> distorted normalized coordinates (Brown–Conrady,
  // OpenCV form).
  Eigen::Vector2d Distort(const Eigen::Vector2d& xy) const;
  // Inverse of Distort by Newton's method with the analytic Jacobian; converges to 1e-12 inside the
  // image for the distortions real lenses have. Returns the input unchanged when there is no
  // distortion.
  Eigen::Vector2d Undistort(const Eigen::Vector2d& xy_distorted) const;

  // Point in the camera frame (z > 0) -> pixel. Precondition: z > 0.
  Eigen::Vector2d Project(const Eigen::Vector3d& p_cam) const;
  // Pixel and depth z (metres along the axis) -> point in the camera frame.
  Eigen::Vector3d Unproject(const Eigen::Vector2d& pixel, double depth_z) const;
  // Whether a pixel position lies inside the image (with centres at integers, [-0.5, w-0.5) x
  // [-0.5, h-0.5)).
  bool InImage(const Eigen::Vector2d& pixel) const;

  Status Validate() const { return intrinsics.Validate(); }
};

// For each pixel of an ideal pinhole image `target`, where to sample the distorted image of
// `camera`.
struct UndistortMap {
  int width = 0, height = 0;
  std::vector<float> src_x,
      src_y;  // row-major, width*height each; positions outside the source are kept as is
  // For nearest-neighbour remapping: the packed index (y * src_width + x) of the nearest source
  // pixel, or -1 outside the source. BuildUndistortMap fills it; a map without it (or a source of
  // another size or stride) is remapped from src_x / src_y instead.
  int src_width = 0, src_height = 0;
  std::vector<std::int32_t> nearest;
};
UndistortMap BuildUndistortMap(const CameraModel& camera, const PinholeIntrinsics& target);

// Resamples `src` through `map` into `dst` (resized). Nearest neighbour for depth and labels (never
// blends across a depth edge); bilinear for colour. Pixels whose source lies outside `src` become 0
// / black.
void RemapNearest(ImageView<const std::uint16_t> src, const UndistortMap& map,
                  Image<std::uint16_t>& dst);
void RemapNearest(ImageView<const std::uint8_t> src, const UndistortMap& map,
                  Image<std::uint8_t>& dst);
void RemapBilinear(ImageView<const Rgb8> src, const UndistortMap& map, Image<Rgb8>& dst);

// Per-pixel ray table for fast back-projection: entry y*width+x holds the undistorted normalized
// coordinates (x/z, y/z) of that pixel's centre, so the point at depth z is (rx*z, ry*z, z). Build
// once per camera, reuse per frame.
std::vector<Eigen::Vector2f> BuildRayTable(const CameraModel& camera);

// Float pinhole projection for hot loops over undistorted images (no distortion applied).
struct PinholeF {
  float fx, fy, cx, cy;
  static PinholeF From(const PinholeIntrinsics& k) {
    return {static_cast<float>(k.fx), static_cast<float>(k.fy), static_cast<float>(k.cx),
            static_cast<float>(k.cy)};
  }
  Eigen::Vector2f Project(const Eigen::Vector3f& p) const {
    const float iz = 1.0f / p.z();
    return {fx * p.x() * iz + cx, fy * p.y() * iz + cy};
  }
  Eigen::Vector3f Unproject(float u, float v, float z) const {
    return {(u - cx) / fx * z, (v - cy) / fy * z, z};
  }
};

}  // namespace telemesh
