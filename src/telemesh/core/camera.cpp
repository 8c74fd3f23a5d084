#include "telemesh/core/camera.hpp"

#include <cmath>

#include <fmt/format.h>
#include <Eigen/LU>

namespace telemesh {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Radial factor of the rational model and its derivative with respect to r^2.
struct Radial {
  double factor;
  double d_factor_d_r2;
};

Radial RadialTerm(const Distortion& d, double r2) {
  const double r4 = r2 * r2, r6 = r4 * r2;
  const double a = 1.0 + d.k1 * r2 + d.k2 * r4 + d.k3 * r6;
  const double b = 1.0 + d.k4 * r2 + d.k5 * r4 + d.k6 * r6;
  const double da = d.k1 + 2.0 * d.k2 * r2 + 3.0 * d.k3 * r4;
  const double db = d.k4 + 2.0 * d.k5 * r2 + 3.0 * d.k6 * r4;
  return {a / b, (da * b - a * db) / (b * b)};
}

template <typename T, typename Sample>
void RemapWith(const UndistortMap& map, Image<T>& dst, Sample sample) {
  dst.Resize(map.width, map.height);
  const std::size_t n = static_cast<std::size_t>(map.width) * static_cast<std::size_t>(map.height);
  T* out = dst.data();
  for (std::size_t i = 0; i < n; ++i) out[i] = sample(map.src_x[i], map.src_y[i]);
}

template <typename T>
void RemapNearestImpl(ImageView<const T> src, const UndistortMap& map, Image<T>& dst) {
  if (!map.nearest.empty() && src.width() == map.src_width && src.height() == map.src_height &&
      src.stride() == src.width()) {
    // A gather through the precomputed table: no rounding per pixel.
    dst.Resize(map.width, map.height);
    const T* in = src.data();
    T* out = dst.data();
    const std::int32_t* idx = map.nearest.data();
    for (std::size_t i = 0, n = map.nearest.size(); i < n; ++i) {
      out[i] = idx[i] >= 0 ? in[idx[i]] : T{};
    }
    return;
  }
  RemapWith(map, dst, [&](float sx, float sy) -> T {
    const int x = static_cast<int>(std::lround(sx));
    const int y = static_cast<int>(std::lround(sy));
    return src.Contains(x, y) ? src(x, y) : T{};
  });
}

}  // namespace

PinholeIntrinsics PinholeIntrinsics::FromFov(int width, int height, double hfov_deg,
                                             double vfov_deg) {
  PinholeIntrinsics k;
  k.width = width;
  k.height = height;
  k.fx = 0.5 * width / std::tan(0.5 * hfov_deg * kPi / 180.0);
  k.fy = 0.5 * height / std::tan(0.5 * vfov_deg * kPi / 180.0);
  k.cx = 0.5 * (width - 1);
  k.cy = 0.5 * (height - 1);
  return k;
}

Status PinholeIntrinsics::Validate() const {
  if (width <= 0 || height <= 0 || static_cast<std::int64_t>(width) * height > kMaxImagePixels) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("image size {} x {} is not a usable size", width, height));
  }
  const struct {
    const char* name;
    double value;
    bool positive;
  } fields[] = {{"fx", fx, true}, {"fy", fy, true}, {"cx", cx, false}, {"cy", cy, false}};
  for (const auto& f : fields) {
    if (!std::isfinite(f.value) || (f.positive && f.value <= 0)) {
      return MakeError(ErrorCode::kOutOfRange,
                       fmt::format("{}: {} is not a {}", f.name, f.value,
                                   f.positive ? "positive focal length" : "finite value"));
    }
  }
  return {};
}

Eigen::Vector2d CameraModel::Distort(const Eigen::Vector2d& xy) const {
  const Distortion& d = distortion;
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = RadialTerm(d, r2).factor;
  return {x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
          y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y};
}

Eigen::Vector2d CameraModel::Undistort(const Eigen::Vector2d& xy_distorted) const {
  if (distortion.IsZero()) return xy_distorted;
  const Distortion& d = distortion;
  Eigen::Vector2d xy = xy_distorted;
  for (int iter = 0; iter < 30; ++iter) {
    const double x = xy.x(), y = xy.y();
    const double r2 = x * x + y * y;
    const Radial rad = RadialTerm(d, r2);
    const Eigen::Vector2d residual = Distort(xy) - xy_distorted;
    Eigen::Matrix2d J;
    J(0, 0) = rad.factor + 2.0 * x * x * rad.d_factor_d_r2 + 2.0 * d.p1 * y + 6.0 * d.p2 * x;
    J(0, 1) = 2.0 * x * y * rad.d_factor_d_r2 + 2.0 * d.p1 * x + 2.0 * d.p2 * y;
    J(1, 0) = 2.0 * x * y * rad.d_factor_d_r2 + 2.0 * d.p1 * x + 2.0 * d.p2 * y;
    J(1, 1) = rad.factor + 2.0 * y * y * rad.d_factor_d_r2 + 6.0 * d.p1 * y + 2.0 * d.p2 * x;
    const double det = J.determinant();
    if (!(std::abs(det) > 1e-12))
      break;  // outside the lens's invertible region: keep the best estimate
    const Eigen::Vector2d step = J.inverse() * residual;
    xy -= step;
    if (step.squaredNorm() < 1e-26) break;
  }
  return xy;
}

Eigen::Vector2d CameraModel::Project(const Eigen::Vector3d& p_cam) const {
  const Eigen::Vector2d xy = Distort(Eigen::Vector2d(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z()));
  return {intrinsics.fx * xy.x() + intrinsics.cx, intrinsics.fy * xy.y() + intrinsics.cy};
}

Eigen::Vector3d CameraModel::Unproject(const Eigen::Vector2d& pixel, double depth_z) const {
  const Eigen::Vector2d xy = Undistort(Eigen::Vector2d(
      (pixel.x() - intrinsics.cx) / intrinsics.fx, (pixel.y() - intrinsics.cy) / intrinsics.fy));
  return {xy.x() * depth_z, xy.y() * depth_z, depth_z};
}

bool CameraModel::InImage(const Eigen::Vector2d& pixel) const {
  return pixel.x() >= -0.5 && pixel.y() >= -0.5 && pixel.x() < intrinsics.width - 0.5 &&
         pixel.y() < intrinsics.height - 0.5;
}

UndistortMap BuildUndistortMap(const CameraModel& camera, const PinholeIntrinsics& target) {
  UndistortMap map;
  map.width = target.width;
  map.height = target.height;
  const std::size_t n =
      static_cast<std::size_t>(target.width) * static_cast<std::size_t>(target.height);
  map.src_x.resize(n);
  map.src_y.resize(n);
  const PinholeIntrinsics& k = camera.intrinsics;
  for (int v = 0; v < target.height; ++v) {
    for (int u = 0; u < target.width; ++u) {
      const Eigen::Vector2d xy((u - target.cx) / target.fx, (v - target.cy) / target.fy);
      const Eigen::Vector2d xd = camera.Distort(xy);
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(target.width) +
                            static_cast<std::size_t>(u);
      map.src_x[i] = static_cast<float>(k.fx * xd.x() + k.cx);
      map.src_y[i] = static_cast<float>(k.fy * xd.y() + k.cy);
    }
  }
  map.src_width = k.width;
  map.src_height = k.height;
  map.nearest.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const int x = static_cast<int>(std::lround(map.src_x[i]));
    const int y = static_cast<int>(std::lround(map.src_y[i]));
    map.nearest[i] = x >= 0 && y >= 0 && x < k.width && y < k.height
                         ? static_cast<std::int32_t>(y * k.width + x)
                         : -1;
  }
  return map;
}

void RemapNearest(ImageView<const std::uint16_t> src, const UndistortMap& map,
                  Image<std::uint16_t>& dst) {
  RemapNearestImpl(src, map, dst);
}
void RemapNearest(ImageView<const std::uint8_t> src, const UndistortMap& map,
                  Image<std::uint8_t>& dst) {
  RemapNearestImpl(src, map, dst);
}

void RemapBilinear(ImageView<const Rgb8> src, const UndistortMap& map, Image<Rgb8>& dst) {
  RemapWith(map, dst, [&](float sx, float sy) -> Rgb8 {
    const float fx0 = std::floor(sx), fy0 = std::floor(sy);
    const int x0 = static_cast<int>(fx0), y0 = static_cast<int>(fy0);
    if (x0 < 0 || y0 < 0 || x0 + 1 >= src.width() || y0 + 1 >= src.height()) {
      const int x = static_cast<int>(std::lround(sx)), y = static_cast<int>(std::lround(sy));
      return src.Contains(x, y) ? src(x, y) : Rgb8{};
    }
    const float ax = sx - fx0, ay = sy - fy0;
    const Rgb8 c00 = src(x0, y0), c10 = src(x0 + 1, y0), c01 = src(x0, y0 + 1),
               c11 = src(x0 + 1, y0 + 1);
    auto mix = [&](std::uint8_t a, std::uint8_t b, std::uint8_t c, std::uint8_t e) {
      const float top =
          static_cast<float>(a) + ax * (static_cast<float>(b) - static_cast<float>(a));
      const float bottom =
          static_cast<float>(c) + ax * (static_cast<float>(e) - static_cast<float>(c));
      return static_cast<std::uint8_t>(std::lround(top + ay * (bottom - top)));
    };
    return {mix(c00.r, c10.r, c01.r, c11.r), mix(c00.g, c10.g, c01.g, c11.g),
            mix(c00.b, c10.b, c01.b, c11.b)};
  });
}

std::vector<Eigen::Vector2f> BuildRayTable(const CameraModel& camera) {
  const PinholeIntrinsics& k = camera.intrinsics;
  std::vector<Eigen::Vector2f> rays(static_cast<std::size_t>(k.width) *
                                    static_cast<std::size_t>(k.height));
  for (int v = 0; v < k.height; ++v) {
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector2d xy =
          camera.Undistort(Eigen::Vector2d((u - k.cx) / k.fx, (v - k.cy) / k.fy));
      rays[static_cast<std::size_t>(v) * static_cast<std::size_t>(k.width) +
           static_cast<std::size_t>(u)] = xy.cast<float>();
    }
  }
  return rays;
}

}  // namespace telemesh
