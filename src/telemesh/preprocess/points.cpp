#include "telemesh/preprocess/points.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>

namespace telemesh::preprocess {
namespace {

constexpr std::int64_t kRowGrain = 8;
constexpr std::uint32_t kInfBits =
    0x7f800000u;  // +inf as float bits: positive floats order as ints

std::uint32_t FloatBits(float f) {
  std::uint32_t u;
  static_assert(sizeof(u) == sizeof(f));
  std::memcpy(&u, &f, sizeof(u));
  return u;
}

float BitsFloat(std::uint32_t u) {
  float f;
  std::memcpy(&f, &u, sizeof(f));
  return f;
}

// CameraModel::Project in float for the per-point loop (the same OpenCV Brown–Conrady form as
// CameraModel::Distort); w and h are the image's right and bottom edges (width - 0.5).
struct ColourLens {
  float fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6, w, h;
  static ColourLens From(const CameraModel& c) {
    auto f = [](double v) { return static_cast<float>(v); };
    const Distortion& d = c.distortion;
    const PinholeIntrinsics& k = c.intrinsics;
    return {f(k.fx), f(k.fy), f(k.cx), f(k.cy), f(d.k1), f(d.k2),          f(d.p1),
            f(d.p2), f(d.k3), f(d.k4), f(d.k5), f(d.k6), f(k.width - 0.5), f(k.height - 0.5)};
  }
  Eigen::Vector2f Project(const Eigen::Vector3f& p) const {
    const float iz = 1.0f / p.z();
    const float x = p.x() * iz, y = p.y() * iz;
    const float r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    const float radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6);
    const float xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    const float yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
    return {fx * xd + cx, fy * yd + cy};
  }
};

}  // namespace

Rgb8 SampleBilinearRgb8(const ColorImage& image, float x, float y) {
  const Eigen::Vector3f c = SampleBilinear(image, x, y);
  const auto q = [](float v) {
    return static_cast<std::uint8_t>(std::clamp(v + 0.5f, 0.0f, 255.0f));
  };
  return {q(c.x()), q(c.y()), q(c.z())};
}

PointExtractor::PointExtractor(const SensorCalibration& sensor)
    : sensor_(sensor), rays_(BuildRayTable(sensor.depth_camera)) {
  color_registered_ = sensor.ColorRegistered();
}

void PointExtractor::Extract(const RGBDFrame& frame, const Transform3f& T_out_depth,
                             const PointExtractionConfig& config, const Parallel& pool,
                             PointCloud& out) {
  out.Clear();
  pixel_.clear();
  const int w = frame.depth.width(), h = frame.depth.height();
  const std::size_t n_px = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  if (n_px == 0 || rays_.size() != n_px) return;
  const int stride = std::max(1, config.stride);
  const bool masked = !frame.mask.empty() && frame.mask.width() == w && frame.mask.height() == h;
  const bool fg_only = config.foreground_only && masked;
  const float inv_units = 1.0f / frame.depth.units_per_m;
  const float z_min = static_cast<float>(config.min_depth_m);
  const float z_max = config.max_depth_m > 0 ? static_cast<float>(config.max_depth_m)
                                             : std::numeric_limits<float>::max();
  grid_.resize(n_px);

  // Seed 000 eq. 2, through the ray table: X = rx * Z, Y = ry * Z (rx, ry undistorted).
  pool.For(0, h, kRowGrain, [&](std::int64_t y0, std::int64_t y1) {
    for (std::int64_t y = y0; y < y1; ++y) {
      const std::uint16_t* row = frame.depth.raw.data() + y * w;
      const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
      for (int x = 0; x < w; ++x) {
        const float z = static_cast<float>(row[x]) * inv_units;
        const Eigen::Vector2f& r = rays_[base + static_cast<std::size_t>(x)];
        grid_[base + static_cast<std::size_t>(x)] = (z > 0 && z >= z_min && z <= z_max)
                                                        ? Eigen::Vector3f(r.x() * z, r.y() * z, z)
                                                        : Eigen::Vector3f::Zero();
      }
    }
  });

  // Normals from the grid (GridNormal's rule); a pixel without one keeps a zero normal.
  const bool want_normals = config.normals || config.drop_without_normal;
  if (want_normals) {
    grid_n_.resize(n_px);
    const Eigen::Vector3f* const grid = grid_.data();
    const auto point = [grid, w](int x, int y, Eigen::Vector3f& p) {
      p = grid[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) +
               static_cast<std::size_t>(x)];
      return p.z() > 0;
    };
    pool.For(0, h, kRowGrain, [&](std::int64_t y0, std::int64_t y1) {
      for (std::int64_t yy = y0; yy < y1; ++yy) {
        const int y = static_cast<int>(yy);
        if (y % stride != 0) continue;
        for (int x = 0; x < w; x += stride) {
          Eigen::Vector3f& n = grid_n_[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) +
                                       static_cast<std::size_t>(x)];
          if (!GridNormal(point, x, y, w, h, config.normal_rule, n)) n.setZero();
        }
      }
    });
  }

  // Count the kept pixels per kept row, then write each row at its prefix offset (parallel,
  // deterministic order).
  const int rows = (h + stride - 1) / stride;
  row_count_.assign(static_cast<std::size_t>(rows) + 1, 0);
  auto keep = [&](std::size_t i) {
    if (grid_[i].z() <= 0) return false;
    if (fg_only && frame.mask.data()[i] == 0) return false;
    if (config.drop_without_normal && grid_n_[i].z() == 0 && grid_n_[i].x() == 0 &&
        grid_n_[i].y() == 0)
      return false;
    return true;
  };
  pool.For(0, rows, kRowGrain, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const std::size_t base = static_cast<std::size_t>(r * stride) * static_cast<std::size_t>(w);
      std::uint32_t c = 0;
      for (int x = 0; x < w; x += stride) c += keep(base + static_cast<std::size_t>(x)) ? 1u : 0u;
      row_count_[static_cast<std::size_t>(r) + 1] = c;
    }
  });
  for (std::size_t r = 1; r < row_count_.size(); ++r) row_count_[r] += row_count_[r - 1];
  const std::size_t total = row_count_.back();
  const bool with_color = config.colors && !frame.color.empty();
  out.positions.resize(total);
  if (config.normals) out.normals.resize(total);
  if (with_color) out.colors.resize(total);
  if (masked) out.labels.resize(total);
  pixel_.resize(total);
  pool.For(0, rows, kRowGrain, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const std::size_t base = static_cast<std::size_t>(r * stride) * static_cast<std::size_t>(w);
      std::size_t k = row_count_[static_cast<std::size_t>(r)];
      for (int x = 0; x < w; x += stride) {
        const std::size_t i = base + static_cast<std::size_t>(x);
        if (!keep(i)) continue;
        out.positions[k] = T_out_depth * grid_[i];
        if (config.normals) out.normals[k] = T_out_depth.Rotate(grid_n_[i]);
        if (masked) out.labels[k] = frame.mask.data()[i];
        pixel_[k] = static_cast<std::uint32_t>(i);
        ++k;
      }
    }
  });
  if (!with_color || total == 0) return;

  const auto n_pts = static_cast<std::int64_t>(total);
  constexpr std::int64_t kPointGrain = 4096;
  if (color_registered_ && frame.color.width() == w && frame.color.height() == h) {
    pool.For(0, n_pts, kPointGrain, [&](std::int64_t a, std::int64_t b) {
      for (std::int64_t k = a; k < b; ++k)
        out.colors[static_cast<std::size_t>(k)] =
            frame.color.data()[pixel_[static_cast<std::size_t>(k)]];
    });
    return;
  }

  // Colour registration: depth camera -> colour camera (T_color_depth), projected with the colour
  // lens, sampled bilinearly.
  const CameraModel& cc = sensor_.color_camera;
  const Transform3f T_color_depth = sensor_.T_color_depth.cast<float>();
  color_px_.resize(total);
  color_z_.resize(total);
  const ColourLens lens = ColourLens::From(cc);
  pool.For(0, n_pts, kPointGrain, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t kk = a; kk < b; ++kk) {
      const auto k = static_cast<std::size_t>(kk);
      const Eigen::Vector3f pc = T_color_depth * grid_[pixel_[k]];
      color_z_[k] = 0;
      if (pc.z() <= 0) continue;
      const Eigen::Vector2f px = lens.Project(pc);
      if (!(px.x() >= -0.5f && px.y() >= -0.5f && px.x() < lens.w && px.y() < lens.h)) continue;
      color_px_[k] = px;
      color_z_[k] = pc.z();
    }
  });
  if (config.occlusion_test) {
    // Coarse cells about the size of one depth sample seen in the colour image, so that an occluder
    // covers the cells of the points behind it.
    const double ratio = cc.intrinsics.fx / sensor_.depth_camera.intrinsics.fx * stride;
    zb_cell_ = std::max(1, static_cast<int>(std::ceil(ratio)));
    zb_w_ = (cc.intrinsics.width + zb_cell_ - 1) / zb_cell_;
    zb_h_ = (cc.intrinsics.height + zb_cell_ - 1) / zb_cell_;
    zbuffer_.assign(static_cast<std::size_t>(zb_w_) * static_cast<std::size_t>(zb_h_), kInfBits);
    const float inv_cell = 1.0f / static_cast<float>(zb_cell_);
    auto cell_of = [&](const Eigen::Vector2f& px) {
      const int cx = std::clamp(static_cast<int>((px.x() + 0.5f) * inv_cell), 0, zb_w_ - 1);
      const int cy = std::clamp(static_cast<int>((px.y() + 0.5f) * inv_cell), 0, zb_h_ - 1);
      return static_cast<std::size_t>(cy) * static_cast<std::size_t>(zb_w_) +
             static_cast<std::size_t>(cx);
    };
    pool.For(0, n_pts, kPointGrain, [&](std::int64_t a, std::int64_t b) {
      for (std::int64_t kk = a; kk < b; ++kk) {
        const auto k = static_cast<std::size_t>(kk);
        if (color_z_[k] <= 0) continue;
        std::atomic_ref<std::uint32_t> cell(zbuffer_[cell_of(color_px_[k])]);
        const std::uint32_t bits = FloatBits(color_z_[k]);
        std::uint32_t old = cell.load(std::memory_order_relaxed);
        while (bits < old && !cell.compare_exchange_weak(old, bits, std::memory_order_relaxed)) {
        }
      }
    });
    const float tol = config.occlusion_tolerance_m;
    pool.For(0, n_pts, kPointGrain, [&](std::int64_t a, std::int64_t b) {
      for (std::int64_t kk = a; kk < b; ++kk) {
        const auto k = static_cast<std::size_t>(kk);
        if (color_z_[k] > 0 && color_z_[k] > BitsFloat(zbuffer_[cell_of(color_px_[k])]) + tol)
          color_z_[k] = 0;
      }
    });
  }
  pool.For(0, n_pts, kPointGrain, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t kk = a; kk < b; ++kk) {
      const auto k = static_cast<std::size_t>(kk);
      out.colors[k] = color_z_[k] > 0
                          ? SampleBilinearRgb8(frame.color, color_px_[k].x(), color_px_[k].y())
                          : Rgb8{};
    }
  });
}

}  // namespace telemesh::preprocess
