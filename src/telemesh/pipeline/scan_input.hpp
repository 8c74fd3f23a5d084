// A scan's frames as ScanPipeline wants them: depth undistorted to the depth camera's pinhole
// intrinsics, colour registered to it (same size, pixel for pixel). Sources whose colour is
// registered already pass through (remapped only when the lens has distortion); a separate colour
// camera (Kinect v2, Azure Kinect) is sampled at each depth pixel's point.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::pipeline {

// Build once per sensor, reuse per frame (no allocation once warm). One Prepare at a time.
class ScanFrameAdapter {
 public:
  explicit ScanFrameAdapter(const SensorCalibration& sensor);

  // The pinhole intrinsics of the images Prepare gives.
  const PinholeIntrinsics& intrinsics() const { return K_; }
  // Fills depth and colour (colour empty when the frame has none or with_color is false). The
  // frame's depth must have the depth camera's size; a colour image of the wrong size is ignored.
  void Prepare(const RGBDFrame& frame, bool with_color, const Parallel& pool, DepthImage& depth,
               ColorImage& color);

 private:
  SensorCalibration sensor_;
  PinholeIntrinsics K_;
  bool distorted_ = false;
  bool color_registered_ = false;
  UndistortMap map_;
  std::vector<Eigen::Vector2f> rays_;  // of the undistorted image (pinhole)
};

}  // namespace telemesh::pipeline
