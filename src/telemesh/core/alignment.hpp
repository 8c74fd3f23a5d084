// Closed-form alignment of corresponding point sets.
#pragma once

#include <span>

#include <Eigen/Core>

namespace telemesh {

// Least-squares R, t, s with dst ~ s R src + t (Umeyama 1991). Precondition: equal sizes >= 3, not
// collinear. with_scale = false gives the rigid fit (Kabsch with the reflection guard).
struct SimilarityTransform {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double s = 1;
};
SimilarityTransform Umeyama(std::span<const Eigen::Vector3d> src,
                            std::span<const Eigen::Vector3d> dst, bool with_scale);

}  // namespace telemesh
