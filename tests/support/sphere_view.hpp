// A synthetic depth view for fusion tests and benchmarks: a camera on the z axis looking at the
// origin (from -z, or from +z turned round), seeing a sphere in front of a wall 4 m away, with a
// mask that keeps the sphere. Exact depth (ray-sphere intersection), millimetre units.
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::testing {

struct SphereView {
  DepthImage depth;
  MaskImage mask;
  Transform3d T_world_cam;
};

// The Kinect v2 depth camera as a pinhole: 512 x 424, 70.6 x 60 degrees.
inline PinholeIntrinsics KinectV2Depth() {
  return PinholeIntrinsics::FromFov(512, 424, 70.6, 60.0);
}

// Camera at (0, 0, eye_z); sphere of radius r at c_world (world frame).
inline SphereView RenderSphereView(const PinholeIntrinsics& k, double eye_z,
                                   const Eigen::Vector3d& c_world, double r) {
  SphereView view{DepthImage{Image<std::uint16_t>(k.width, k.height, 0), 1000.0f},
                  MaskImage(k.width, k.height, 0), Transform3d::Identity()};
  const Eigen::Matrix3d R = eye_z < 0 ? Eigen::Matrix3d::Identity()
                                      : Eigen::Matrix3d(Eigen::Vector3d(-1, 1, -1).asDiagonal());
  view.T_world_cam = Transform3d::FromRt(R, Eigen::Vector3d(0, 0, eye_z));
  const Eigen::Vector3d c = R.transpose() * (c_world - Eigen::Vector3d(0, 0, eye_z));
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d ray((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
      double z = 4.0;
      const double a = ray.squaredNorm(), b = -2 * ray.dot(c), cc = c.squaredNorm() - r * r;
      const double disc = b * b - 4 * a * cc;
      if (disc >= 0) {
        z = (-b - std::sqrt(disc)) / (2 * a);
        view.mask(u, v) = 1;
      }
      view.depth.raw(u, v) = static_cast<std::uint16_t>(std::lround(z * 1000.0));
    }
  return view;
}

}  // namespace telemesh::testing
