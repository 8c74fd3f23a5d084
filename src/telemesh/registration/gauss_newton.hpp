// Gauss–Newton pieces shared by the point-to-plane ICP (icp.hpp) and the RGB-D tracker
// (tracking/rgbd_tracker.hpp): IRLS weights of the robust kernels, the degeneracy-aware solve of
// the 6x6 normal equations on the twist, and the pose update that the twist stands for.
#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "telemesh/core/transform.hpp"

namespace telemesh::registration {

enum class RobustKernel : std::uint8_t { kNone, kHuber, kTukey };

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

// IRLS weight w = rho'(r) / r of residual r under `kernel` with threshold c > 0. Inline and
// templated on the scalar: it runs per point or pixel.
template <typename S>
inline S KernelWeight(RobustKernel kernel, S r, S c) {
  const S a = std::abs(r);
  switch (kernel) {
    case RobustKernel::kNone:
      return S(1);
    case RobustKernel::kHuber:
      return a <= c ? S(1) : c / a;
    case RobustKernel::kTukey: {
      if (a >= c) return S(0);
      const S u = S(1) - (r / c) * (r / c);
      return u * u;
    }
  }
  return S(1);
}

// The Gauss–Newton step xi = (omega, v) solving H xi = -g in H's eigenbasis, without the
// directions whose eigenvalue is below degenerate_ratio times the largest: the geometry does not
// constrain them (a plane leaves three), so noise must not move the pose along them (Zhang, Kaess
// and Singh 2016, degeneracy-aware solution remapping). Not finite when H or g is not.
inline Vector6d SolveDegenerateAware(const Matrix6d& H, const Vector6d& g,
                                     double degenerate_ratio) {
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(H);
  const Vector6d lambda = eig.eigenvalues();
  const Vector6d proj = eig.eigenvectors().transpose() * (-g);
  Vector6d step_e = Vector6d::Zero();
  const double floor_lambda = degenerate_ratio * lambda(5);
  for (int k = 0; k < 6; ++k)
    if (lambda(k) > floor_lambda && lambda(k) > 0) step_e(k) = proj(k) / lambda(k);
  return eig.eigenvectors() * step_e;
}

// The update the linearization p' = p + omega x p + v stands for: rotation exp(omega) about the
// origin, then translation v. Applied on the left: T <- TwistStep(xi) * T.
inline Transform3d TwistStep(const Vector6d& xi) {
  const Eigen::Vector3d omega = xi.head<3>(), v = xi.tail<3>();
  const double angle = omega.norm();
  return angle > 0 ? Transform3d::FromAxisAngle(omega / angle, angle, v)
                   : Transform3d::FromRt(Eigen::Matrix3d::Identity(), v);
}

}  // namespace telemesh::registration
