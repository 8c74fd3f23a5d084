// Point extraction from one RGB-D frame: back-projection of the depth image (seed 000 eq. 2)
// through the depth camera's ray table (so lens distortion is handled exactly), normals from the
// depth grid, and colour registration into a separate colour camera (Kinect v2) with an optional
// z-buffer occlusion test.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/frame.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::preprocess {

// Normals from an organized depth grid, the one rule every depth-grid normal in telemesh follows
// (PointExtractor here, the pipeline's Hoppe points in pipeline/capture.cpp):
// - a grid neighbour (left, right, up, down) is used when it has a point and lies on the same
//   surface: its depth differs from the pixel's by less than max(min_jump_m, relative_jump * z);
// - on each axis, the central difference of the two neighbours where both are used, the one-sided
//   difference to the pixel itself where one is, no normal where neither is;
// - the normal is the unit cross product of the two differences, turned towards the camera;
// - optionally no normal at grazing incidence: -n . p < min_view_cos |p| (0 keeps every normal).
struct GridNormalRule {
  float relative_jump = 0.03f;
  float min_jump_m = 0.02f;
  float min_view_cos = 0.0f;
};

// The normal of pixel (x, y) of a w x h grid under `rule`, in the camera frame; false when the
// pixel gets none. point(x, y, p) is true and sets p, the pixel's point in the camera frame, when
// pixel (x, y) (always inside the grid) has one. Inline: it runs per pixel in hot loops.
template <typename PointAt>
inline bool GridNormal(const PointAt& point, int x, int y, int w, int h, const GridNormalRule& rule,
                       Eigen::Vector3f& n) {
  Eigen::Vector3f p;
  if (!point(x, y, p)) return false;
  const float max_jump = std::max(rule.min_jump_m, rule.relative_jump * p.z());
  const auto pick = [&](bool inside, int xn, int yn, Eigen::Vector3f& q) {
    return inside && point(xn, yn, q) && std::abs(q.z() - p.z()) < max_jump;
  };
  Eigen::Vector3f l, r, u, d;
  const bool has_l = pick(x > 0, x - 1, y, l), has_r = pick(x + 1 < w, x + 1, y, r);
  const bool has_u = pick(y > 0, x, y - 1, u), has_d = pick(y + 1 < h, x, y + 1, d);
  if ((!has_l && !has_r) || (!has_u && !has_d)) return false;
  const Eigen::Vector3f dx = (has_r ? r : p) - (has_l ? l : p);
  const Eigen::Vector3f dy = (has_d ? d : p) - (has_u ? u : p);
  Eigen::Vector3f c = dx.cross(dy);
  const float len = c.norm();
  if (!(len > 0)) return false;
  c /= len;
  if (c.dot(p) > 0) c = -c;  // towards the camera
  if (rule.min_view_cos > 0 && -c.dot(p) < rule.min_view_cos * p.norm()) return false;
  n = c;
  return true;
}

struct PointExtractionConfig {
  int stride = 1;                    // keep every stride-th pixel in x and y (1 = every pixel)
  double min_depth_m = 0.0;          // drop nearer measurements (0 = no gate)
  double max_depth_m = 0.0;          // drop farther measurements (0 = no gate)
  bool foreground_only = false;      // keep only pixels whose mask label is non-zero (needs a mask)
  bool normals = true;               // normals from the depth grid, oriented towards the camera
  GridNormalRule normal_rule = {};   // which grid neighbours make a normal (GridNormal above)
  bool drop_without_normal = false;  // drop points whose neighbours give no normal (isolated)
  bool colors = true;                // sample the colour image (when the frame has one)
  bool occlusion_test = false;       // colour only points that are the nearest in the colour view
  float occlusion_tolerance_m = 0.03f;  // a point this much behind the nearest one is occluded
};

// Extracts clouds from the frames of one sensor. Build one per sensor and reuse it per frame: the
// ray table, the per-pixel grid and the colour z-buffer are allocated once (first touch of memory
// is expensive). Thread-safety: one Extract at a time per object; Extract parallelizes over rows on
// `pool`.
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
