// Point extraction from one RGB-D frame: back-projection of the depth image (seed 000 eq. 2)
// through the depth camera's ray table (so lens distortion is handled exactly), normals from the
// depth grid, and colour registration into a separate colour camera (Kinect v2) with an optional
// z-buffer occlusion test.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/frame.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::preprocess {

struct PointExtractionConfig {
  int stride = 1;                // keep every stride-th pixel in x and y (1 = every pixel)
  double min_depth_m = 0.0;      // drop nearer measurements (0 = no gate)
  double max_depth_m = 0.0;      // drop farther measurements (0 = no gate)
  bool foreground_only = false;  // keep only pixels whose mask label is non-zero (needs a mask)
  bool normals = true;           // normals from the depth grid, oriented towards the camera
  // Two neighbours on the grid belong to the same surface when their depths differ by less than
  // max(normal_min_jump_m, normal_relative_jump * depth); others are not used for the normal.
  float normal_relative_jump = 0.03f;
  float normal_min_jump_m = 0.02f;
  bool drop_without_normal = false;  // drop points whose neighbours give no normal (isolated)
  bool colors = true;                // sample the colour image (when the frame has one)
  bool occlusion_test = false;       // colour only points that are the nearest in the colour view
  float occlusion_tolerance_m = 0.03f;  // a point this much behind the nearest one is occluded
};

// Extracts clouds from the frames of one sensor. Build one per sensor and reuse it per frame: the
// ray table, the per-pixel grid and the colour z-buffer are allocated once (PITFALLS.md).
// Thread-safety: one Extract at a time per object; Extract parallelizes over rows on `pool`.
class PointExtractor {
 public:
  PointExtractor() = default;
  explicit PointExtractor(const SensorCalibration& sensor);

  const SensorCalibration& sensor() const { return sensor_; }

  // Back-projects `frame` into `out` (cleared, allocations reused), in the frame T_out_depth maps
  // to (T_rig_depth for the rig frame, identity for the camera frame). Points come in row-major
  // pixel order. Attributes: normals if config.normals, colours if config.colors and the frame
  // has a colour image (points the colour camera does not see, or that are occluded, get black),
  // labels if the frame has a mask (the mask value at the pixel). Preconditions: the frame's depth
  // (and mask, colour if present) have the sizes of the sensor's cameras.
  void Extract(const RGBDFrame& frame, const Transform3f& T_out_depth,
               const PointExtractionConfig& config, const Parallel& pool, PointCloud& out);

  // Pixel index (y * width + x) of each point of the last Extract.
  const std::vector<std::uint32_t>& pixel_of_point() const { return pixel_; }

 private:
  SensorCalibration sensor_;
  std::vector<Eigen::Vector2f> rays_;      // per depth pixel: undistorted (x/z, y/z)
  bool color_registered_ = false;          // colour camera == depth camera, identity extrinsics
  std::vector<Eigen::Vector3f> grid_;      // per pixel: point in the depth camera, z = 0 invalid
  std::vector<Eigen::Vector3f> grid_n_;    // per pixel: normal in the depth camera, 0 = none
  std::vector<std::uint32_t> row_count_;   // per kept row: number of points, then prefix sums
  std::vector<Eigen::Vector2f> color_px_;  // per point: position in the colour image
  std::vector<float> color_z_;             // per point: depth in the colour camera, 0 = not seen
  std::vector<std::uint32_t> zbuffer_;     // colour-space z-buffer (float bits), coarse cells
  int zb_cell_ = 1, zb_w_ = 0, zb_h_ = 0;
  std::vector<std::uint32_t> pixel_;
};

// core's SampleBilinear rounded to 8 bits. Precondition: the image is not empty.
Rgb8 SampleBilinearRgb8(const ColorImage& image, float x, float y);

}  // namespace telemesh::preprocess
