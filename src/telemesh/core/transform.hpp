// Rigid transforms named by their frames (docs/CONTRIBUTING.md, "Data and settings"): `T_world_cam`
// maps camera coordinates to world coordinates, and frames chain as `T_world_cam = T_world_rig *
// T_rig_cam`.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "telemesh/core/expected.hpp"

namespace telemesh {

template <typename S>
struct Rigid3 {
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Mat4 = Eigen::Matrix<S, 4, 4>;

  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();

  static Rigid3 Identity() { return {}; }
  static Rigid3 FromRt(const Mat3& rotation, const Vec3& translation) {
    return {rotation, translation};
  }
  // Quaternion (normalized here) and translation, as TUM trajectories store them.
  static Rigid3 FromQuaternion(const Eigen::Quaternion<S>& q, const Vec3& translation) {
    return {q.normalized().toRotationMatrix(), translation};
  }
  // Rotation of `angle_rad` about `axis` (normalized here), then translation.
  static Rigid3 FromAxisAngle(const Vec3& axis, S angle_rad,
                              const Vec3& translation = Vec3::Zero()) {
    return {Eigen::AngleAxis<S>(angle_rad, axis.normalized()).toRotationMatrix(), translation};
  }
  // Takes the upper 3x4 of a homogeneous matrix without checking it; see FromMatrixChecked.
  static Rigid3 FromMatrix(const Mat4& m) {
    return {m.template topLeftCorner<3, 3>(), m.template topRightCorner<3, 1>()};
  }
  // Like FromMatrix, but refuses a matrix whose rotation is not orthonormal with det +1 within
  // `tolerance` or whose last row is not (0 0 0 1); the error names the defect.
  static Expected<Rigid3> FromMatrixChecked(const Mat4& m, S tolerance = S(1e-4));

  Mat4 ToMatrix() const {
    Mat4 m = Mat4::Identity();
    m.template topLeftCorner<3, 3>() = R;
    m.template topRightCorner<3, 1>() = t;
    return m;
  }
  Eigen::Quaternion<S> Quaternion() const { return Eigen::Quaternion<S>(R); }

  // The inverse: if this is T_a_b, the result is T_b_a.
  Rigid3 Inverse() const {
    const Mat3 Rt = R.transpose();
    return {Rt, -(Rt * t)};
  }
  // Composition: T_a_b * T_b_c = T_a_c.
  Rigid3 operator*(const Rigid3& other) const { return {R * other.R, R * other.t + t}; }
  // Maps a point from the right-hand frame to the left-hand one: p_a = T_a_b * p_b.
  Vec3 operator*(const Vec3& p) const { return R * p + t; }
  // Rotates a direction (normals, rays) without translating it.
  Vec3 Rotate(const Vec3& v) const { return R * v; }

  template <typename S2>
  Rigid3<S2> cast() const {
    return {R.template cast<S2>(), t.template cast<S2>()};
  }
};

using Transform3d = Rigid3<double>;
using Transform3f = Rigid3<float>;

// The angle of the rotation that takes a to b, in radians, in [0, pi].
double RotationAngleRad(const Transform3d& a, const Transform3d& b);
// The distance between the translations of a and b, in the units of the transforms.
double TranslationDistance(const Transform3d& a, const Transform3d& b);

extern template struct Rigid3<float>;
extern template struct Rigid3<double>;

}  // namespace telemesh
