// Exact time derivatives of the hand-held camera trajectories (internal to sim). A trajectory is
// written once, templated on its scalar: with double it gives the pose, with Jet (a value and its
// first and second derivative in t, forward-mode automatic differentiation) it gives the angular
// rate and the acceleration as well, to rounding, with no finite differences.
#pragma once

#include <array>
#include <cmath>

#include <Eigen/Core>

#include "telemesh/core/transform.hpp"
#include "telemesh/sim/navigation.hpp"

namespace telemesh::sim::kin {

struct Jet {
  double v = 0, d = 0, dd = 0;  // f, f', f''
  Jet() = default;
  Jet(double value) : v(value) {}  // NOLINT: constants lift implicitly
  Jet(double value, double first, double second) : v(value), d(first), dd(second) {}
};

inline Jet operator+(Jet a, Jet b) { return {a.v + b.v, a.d + b.d, a.dd + b.dd}; }
inline Jet operator-(Jet a, Jet b) { return {a.v - b.v, a.d - b.d, a.dd - b.dd}; }
inline Jet operator-(Jet a) { return {-a.v, -a.d, -a.dd}; }
inline Jet operator*(Jet a, Jet b) {
  return {a.v * b.v, a.d * b.v + a.v * b.d, a.dd * b.v + 2.0 * a.d * b.d + a.v * b.dd};
}
inline Jet operator/(Jet a, Jet b) {
  const double q = a.v / b.v;
  const double qd = (a.d - q * b.d) / b.v;
  return {q, qd, (a.dd - 2.0 * qd * b.d - q * b.dd) / b.v};
}
inline Jet& operator+=(Jet& a, Jet b) { return a = a + b; }
inline Jet& operator*=(Jet& a, Jet b) { return a = a * b; }
inline Jet sin(Jet a) {
  const double s = std::sin(a.v), c = std::cos(a.v);
  return {s, c * a.d, c * a.dd - s * a.d * a.d};
}
inline Jet cos(Jet a) {
  const double s = std::sin(a.v), c = std::cos(a.v);
  return {c, -s * a.d, -s * a.dd - c * a.d * a.d};
}
inline Jet sqrt(Jet a) {
  const double r = std::sqrt(a.v);
  return {r, a.d / (2.0 * r), a.dd / (2.0 * r) - a.d * a.d / (4.0 * r * r * r)};
}
inline Jet exp(Jet a) {
  const double e = std::exp(a.v);
  return {e, e * a.d, e * (a.dd + a.d * a.d)};
}
inline double Value(double a) { return a; }
inline double Value(Jet a) { return a.v; }

template <typename S>
using V3 = std::array<S, 3>;

template <typename S>
V3<S> operator+(const V3<S>& a, const V3<S>& b) {
  return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}
template <typename S>
V3<S> operator-(const V3<S>& a, const V3<S>& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
template <typename S>
V3<S> operator*(S s, const V3<S>& a) {
  return {s * a[0], s * a[1], s * a[2]};
}
template <typename S>
S Dot(const V3<S>& a, const V3<S>& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
template <typename S>
V3<S> Cross(const V3<S>& a, const V3<S>& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
template <typename S>
V3<S> Normalized(const V3<S>& a) {
  using std::sqrt;
  return (S(1.0) / sqrt(Dot(a, a))) * a;
}

// A rigid motion: rotation by its columns, and translation (T_world_cam: camera axes in the world,
// camera centre).
template <typename S>
struct Pose {
  std::array<V3<S>, 3> col;
  V3<S> t;
  V3<S> Rotate(const V3<S>& v) const { return v[0] * col[0] + v[1] * col[1] + v[2] * col[2]; }
  Pose operator*(const Pose& o) const {
    return {{Rotate(o.col[0]), Rotate(o.col[1]), Rotate(o.col[2])}, Rotate(o.t) + t};
  }
};

// OpenCV camera axes looking from eye at target, x level (rig_preset's LookAt, for any scalar).
template <typename S>
Pose<S> LookAt(const V3<S>& eye, const V3<S>& target) {
  const V3<S> z = Normalized(target - eye);
  const V3<S> x = Normalized(V3<S>{z[1], -z[0], S(0.0)});  // z x up
  return {{x, Cross(z, x), z}, eye};
}

// Rotation by the rotation vector r (Rodrigues), with translation t; r must not be zero.
template <typename S>
Pose<S> FromRotationVector(const V3<S>& r, const V3<S>& t) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const S angle = sqrt(Dot(r, r));
  const V3<S> k = (S(1.0) / angle) * r;
  const S s = sin(angle), h = sin(S(0.5) * angle), c1 = S(2.0) * h * h;  // 1 - cos, no cancellation
  Pose<S> p;
  for (int j = 0; j < 3; ++j) {
    V3<S> e{S(0.0), S(0.0), S(0.0)};
    e[static_cast<std::size_t>(j)] = S(1.0);
    // R e = e cos + (k x e) sin + k (k . e)(1 - cos)
    p.col[static_cast<std::size_t>(j)] = e + s * Cross(k, e) + c1 * (Dot(k, e) * k - e);
  }
  p.t = t;
  return p;
}

inline Transform3d ToTransform(const Pose<double>& p) {
  Eigen::Matrix3d R;
  for (int j = 0; j < 3; ++j)
    R.col(j) = Eigen::Vector3d(p.col[static_cast<std::size_t>(j)][0],
                               p.col[static_cast<std::size_t>(j)][1],
                               p.col[static_cast<std::size_t>(j)][2]);
  return Transform3d::FromRt(R, Eigen::Vector3d(p.t[0], p.t[1], p.t[2]));
}

// The true IMU readings of a body whose pose (with derivatives) is `p`: angular rate
// w = vee(R^T dR/dt) and specific force f = R^T (d2p/dt2 - g), both in the body frame; z-up world.
inline void ImuTruth(const Pose<Jet>& p, Eigen::Vector3d& accel, Eigen::Vector3d& gyro) {
  Eigen::Matrix3d R, dR;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) {
      R(i, j) = p.col[static_cast<std::size_t>(j)][static_cast<std::size_t>(i)].v;
      dR(i, j) = p.col[static_cast<std::size_t>(j)][static_cast<std::size_t>(i)].d;
    }
  const Eigen::Matrix3d W = R.transpose() * dR;  // skew-symmetric up to rounding
  gyro = 0.5 * Eigen::Vector3d(W(2, 1) - W(1, 2), W(0, 2) - W(2, 0), W(1, 0) - W(0, 1));
  const Eigen::Vector3d a(p.t[0].dd, p.t[1].dd, p.t[2].dd);
  accel = R.transpose() * (a - GravityEnu());
}

// Hand tremor: a small rigid motion of three sinusoids per axis (1.3, 2.9 and 5.3 Hz, phases[12]
// seeded), RMS tremor_m of translation and tremor_deg of rotation per axis.
template <typename S>
Pose<S> Tremor(S t, const double* phases, double tremor_m, double tremor_deg) {
  using std::sin;
  constexpr double kHz[3] = {1.3, 2.9, 5.3};
  constexpr double kTwoPi = 6.283185307179586;
  V3<S> dt{S(0.0), S(0.0), S(0.0)}, dr{S(0.0), S(0.0), S(0.0)};
  for (std::size_t a = 0; a < 3; ++a) {
    for (std::size_t k = 0; k < 3; ++k) {
      dt[a] += sin(S(kTwoPi * kHz[k]) * t + S(phases[a * 3 + k]));
      dr[a] += sin(S(kTwoPi * kHz[k]) * t + S(phases[(a * 3 + k + 5) % 12]));
    }
  }
  // Each sum of three unit sinusoids has RMS sqrt(3/2).
  const double scale = 1.0 / std::sqrt(1.5);
  dt = S(tremor_m * scale) * dt;
  dr = S(tremor_deg * 3.141592653589793 / 180.0 * scale) * dr;
  if (!(Value(Dot(dr, dr)) > 0.0)) {
    return {{V3<S>{S(1.0), S(0.0), S(0.0)}, V3<S>{S(0.0), S(1.0), S(0.0)},
             V3<S>{S(0.0), S(0.0), S(1.0)}},
            dt};
  }
  return FromRotationVector(dr, dt);
}

}  // namespace telemesh::sim::kin
