#include "telemesh/pipeline/scan_input.hpp"

#include <algorithm>
#include <cmath>

namespace telemesh::pipeline {

ScanFrameAdapter::ScanFrameAdapter(const SensorCalibration& sensor)
    : sensor_(sensor), K_(sensor.depth_camera.intrinsics) {
  const CameraModel& d = sensor.depth_camera;
  distorted_ = !d.distortion.IsZero();
  color_registered_ = sensor.ColorRegistered();
  if (distorted_) map_ = BuildUndistortMap(d, K_);
  if (!color_registered_) {
    CameraModel pinhole;
    pinhole.intrinsics = K_;
    rays_ = BuildRayTable(pinhole);
  }
}

void ScanFrameAdapter::Prepare(const RGBDFrame& frame, bool with_color, const Parallel& pool,
                               DepthImage& depth, ColorImage& color) {
  if (distorted_) {
    RemapNearest(frame.depth.raw.view(), map_, depth.raw);
  } else {
    depth.raw = frame.depth.raw;  // reuses depth's allocation
  }
  depth.units_per_m = frame.depth.units_per_m;
  const CameraModel& cam = sensor_.color_camera;
  const bool have_color = with_color && !frame.color.empty() &&
                          frame.color.width() == cam.intrinsics.width &&
                          frame.color.height() == cam.intrinsics.height;
  if (!have_color) {
    color = ColorImage();
    return;
  }
  if (color_registered_) {
    if (distorted_) {
      RemapBilinear(frame.color.view(), map_, color);
    } else {
      color = frame.color;
    }
    return;
  }
  // A separate colour camera: each depth pixel's point, seen from the colour camera.
  const int w = depth.width(), h = depth.height();
  color.Resize(w, h);
  const float inv_units = 1.0f / depth.units_per_m;
  const Transform3d& T = sensor_.T_color_depth;
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < w; ++x) {
        const std::uint16_t raw = depth.raw(x, y);
        Rgb8 out{};
        if (raw != 0) {
          const float z = static_cast<float>(raw) * inv_units;
          const Eigen::Vector2f& r = rays_[static_cast<std::size_t>(y) * w + x];
          const Eigen::Vector3d p_depth(r.x() * z, r.y() * z, z);
          const Eigen::Vector3d p_color = T * p_depth;
          if (p_color.z() > 0) {
            const Eigen::Vector2d px = cam.Project(p_color);
            if (cam.InImage(px)) {
              const Eigen::Vector3f c = SampleBilinear(frame.color, static_cast<float>(px.x()),
                                                       static_cast<float>(px.y()));
              const auto q = [](float v) {
                return static_cast<std::uint8_t>(std::clamp(v + 0.5f, 0.0f, 255.0f));
              };
              out = {q(c.x()), q(c.y()), q(c.z())};
            }
          }
        }
        color(x, y) = out;
      }
    }
  });
}

}  // namespace telemesh::pipeline
