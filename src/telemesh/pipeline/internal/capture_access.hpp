// Not the pipeline's API: what the benchmark harness reads out of a CapturePipeline to hand peers
// (Open3D, PCL) exactly the depth it fused. Only the harness and the pipeline's tests include this.
#pragma once

#include <cstddef>

#include "telemesh/pipeline/capture.hpp"

namespace telemesh::pipeline::internal {

// Camera `sensor`'s input as the last Process left it: the undistorted, cleaned depth, the mask
// built for it (empty when its frame had none and no segmentation step made one; the frame's own
// mask when no step edited it, valid while that frame set lives) and the ideal intrinsics every
// method used. References into the pipeline, valid until its next Process.
struct CameraInput {
  const DepthImage& depth;
  const MaskImage& mask;
  const PinholeIntrinsics& intrinsics;
};

struct CaptureAccess {
  // Throws std::out_of_range when `sensor` is not a camera of the rig.
  static CameraInput LastInput(const CapturePipeline& pipe, std::size_t sensor) {
    const CapturePipeline::Sensor& s = pipe.sensors_.at(sensor);
    return {s.undistorted, s.used_mask != nullptr ? *s.used_mask : s.mask, s.ideal};
  }
};

inline CameraInput LastInput(const CapturePipeline& pipe, std::size_t sensor) {
  return CaptureAccess::LastInput(pipe, sensor);
}

}  // namespace telemesh::pipeline::internal
