#include "telemesh/core/transform.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace telemesh {

template <typename S>
Expected<Rigid3<S>> Rigid3<S>::FromMatrixChecked(const Mat4& m, S tolerance) {
  const Mat3 r = m.template topLeftCorner<3, 3>();
  const S orth = (r.transpose() * r - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (!std::isfinite(static_cast<double>(m.sum()))) {
    return MakeError(ErrorCode::kCorrupt, "transform matrix has a non-finite entry");
  }
  if (orth > tolerance) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("rotation is not orthonormal (|R^T R - I| = {:.3g} > {:.3g})",
                                 static_cast<double>(orth), static_cast<double>(tolerance)));
  }
  if (r.determinant() < S(0)) {
    return MakeError(ErrorCode::kCorrupt,
                     "rotation has determinant -1 (a reflection, not a rotation)");
  }
  const Eigen::Matrix<S, 1, 4> last = m.template bottomRows<1>();
  if ((last - Eigen::Matrix<S, 1, 4>(0, 0, 0, 1)).cwiseAbs().maxCoeff() > tolerance) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("last row is ({} {} {} {}), not (0 0 0 1)",
                                 static_cast<double>(last[0]), static_cast<double>(last[1]),
                                 static_cast<double>(last[2]), static_cast<double>(last[3])));
  }
  return Rigid3<S>{r, m.template topRightCorner<3, 1>()};
}

double RotationAngleRad(const Transform3d& a, const Transform3d& b) {
  const Eigen::Matrix3d d = a.R.transpose() * b.R;
  // Through the quaternion: acos of the trace loses precision near 0 and pi.
  const Eigen::Quaterniond q(d);
  const double s = q.vec().norm();
  return 2.0 * std::atan2(s, std::abs(q.w()));
}

double TranslationDistance(const Transform3d& a, const Transform3d& b) {
  return (a.t - b.t).norm();
}

template struct Rigid3<float>;
template struct Rigid3<double>;

}  // namespace telemesh
