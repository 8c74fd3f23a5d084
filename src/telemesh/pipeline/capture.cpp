#include "telemesh/pipeline/capture.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "telemesh/core/mesh_normals.hpp"
#include "telemesh/preprocess/points.hpp"

namespace telemesh::pipeline {
namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

fusion::TsdfConfig TsdfFor(const CaptureConfig& c) {
  fusion::TsdfConfig t;
  t.voxel_m = c.voxel_m;
  t.truncation_m = c.truncation_voxels * c.voxel_m;
  t.max_depth_m = c.depth.max_depth_m > 0 ? c.depth.max_depth_m : 10.0f;
  t.min_depth_m = c.depth.min_depth_m;
  t.weighting = c.weighting;
  return t;
}

constexpr std::string_view kMethodNames[] = {"tsdf", "occupancy", "hoppe", "organized"};
constexpr std::string_view kHoppeNormalNames[] = {"grid", "knn-tree", "knn-sensor"};

// The enum value whose name is `name`, or kInvalidArgument naming `what` and the choices.
template <typename Enum, std::size_t N>
Expected<Enum> ParseChoice(std::string_view name, const std::string_view (&names)[N],
                           std::string_view what) {
  for (std::size_t i = 0; i < N; ++i) {
    if (name == names[i]) return static_cast<Enum>(i);
  }
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("{}: '{}' is not one of {}", what, name, fmt::join(names, ", ")));
}

}  // namespace

Expected<SurfaceMethod> ParseSurfaceMethod(std::string_view name) {
  return ParseChoice<SurfaceMethod>(name, kMethodNames, "method");
}

std::string_view SurfaceMethodName(SurfaceMethod m) {
  return kMethodNames[static_cast<std::size_t>(m)];
}

Expected<HoppeNormals> ParseHoppeNormals(std::string_view name) {
  return ParseChoice<HoppeNormals>(name, kHoppeNormalNames, "hoppe-normals");
}

std::string_view HoppeNormalsName(HoppeNormals n) {
  return kHoppeNormalNames[static_cast<std::size_t>(n)];
}

CapturePipeline::CapturePipeline(const Rig& rig, const CaptureConfig& config)
    : rig_(rig), config_(config), volume_(TsdfFor(config)), frame_volume_(TsdfFor(config)) {
  sensors_.resize(rig.size());
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const CameraModel& cam = rig.sensors[i].depth_camera;
    Sensor& s = sensors_[i];
    s.ideal = cam.intrinsics;  // same size and focal length, distortion removed
    if (!cam.distortion.IsZero()) s.map = BuildUndistortMap(cam, s.ideal);
    s.background = preprocess::BackgroundModel(config.segmentation.background_config);
  }
  std::vector<PinholeIntrinsics> tiles;
  for (const SensorCalibration& s : rig.sensors) tiles.push_back(s.color_camera.intrinsics);
  tile_layout_ = texture::MakeTileLayout(tiles);
}

bool CapturePipeline::WholeImageSegmentation(const Sensor& s) const {
  const SegmentationConfig& c = config_.segmentation;
  return c.remove_floor || c.components || (c.background && s.background.frames() > 0);
}

preprocess::PixelBox CapturePipeline::ForegroundBox(const RGBDFrame& f, const Sensor& s,
                                                    const DepthImage& depth,
                                                    preprocess::RawRange gate) const {
  const preprocess::PixelBox whole{0, 0, depth.width(), depth.height()};
  const SegmentationConfig& c = config_.segmentation;
  // Only the frame's mask and z_max may select the pixels, and only a method that reads nothing
  // else: tsdf carves free space along the masked-out pixels, and the background model, the floor
  // fit and the components read the whole image.
  if (config_.method == SurfaceMethod::kTsdf || WholeImageSegmentation(s)) return whole;
  if (c.use_masks && !f.mask.empty()) {
    // A distorted camera's mask is resampled later (Segment); its box is not this one.
    if (!s.map.src_x.empty() || f.mask.width() != depth.width() ||
        f.mask.height() != depth.height()) {
      return whole;
    }
    return preprocess::NonZeroBox(f.mask);
  }
  if (c.z_max_m > 0) {
    // Segment keeps d < z_max (ThresholdMask).
    const auto z_max = static_cast<std::uint32_t>(c.z_max_m * depth.units_per_m);
    if (z_max <= gate.lo) return {};
    gate.hi = static_cast<std::uint16_t>(std::min<std::uint32_t>(gate.hi, z_max - 1));
    return preprocess::DepthRangeBox(depth, gate);
  }
  return whole;
}

void CapturePipeline::CleanDepth(const RGBDFrame& f, Sensor& s, const Parallel& pool,
                                 CaptureResult& out, bool foreground_only) {
  const DepthCleanupConfig& c = config_.depth;
  const SensorCalibration& cal = rig_.sensors[f.sensor_id];
  const float lo = std::max(c.min_depth_m, static_cast<float>(cal.min_depth_m));
  const float hi = cal.max_depth_m > 0 && c.max_depth_m > 0
                       ? std::min(c.max_depth_m, static_cast<float>(cal.max_depth_m))
                       : std::max(c.max_depth_m, static_cast<float>(cal.max_depth_m));
  const DepthImage* in = &f.depth;
  if (!s.map.src_x.empty()) {
    // Nearest-neighbour resampling keeps depth edges sharp (no blend of foreground and background).
    RemapNearest(f.depth.raw.view(), s.map, s.undistorted.raw);
    s.undistorted.units_per_m = f.depth.units_per_m;
    in = &s.undistorted;
  }
  s.roi = {0, 0, f.depth.width(), f.depth.height()};
  if (!c.temporal_median && !c.fill_holes && !c.bilateral) {
    // The default clean-up (gate, flying pixels) in one pass from the frame into the sensor's
    // buffer, and only over the foreground's box when nothing else is read: on the ZED Mini desk
    // frame the box is a third of the image.
    if (foreground_only && c.foreground_box) {
      s.roi = ForegroundBox(f, s, *in, preprocess::GateRange(in->units_per_m, lo, hi));
    }
    out.flying_pixels_removed += preprocess::GateAndRemoveFlyingPixels(
        *in, lo, hi, c.remove_flying_pixels ? &c.flying : nullptr, s.roi, s.undistorted, s.scratch,
        pool);
    return;
  }
  if (in == &f.depth) {
    s.undistorted.raw = f.depth.raw;  // into a reused buffer: the filters below edit it
    s.undistorted.units_per_m = f.depth.units_per_m;
  }
  preprocess::GateDepth(s.undistorted, lo, hi);
  if (c.temporal_median) s.median.Apply(s.undistorted);
  if (c.fill_holes) preprocess::FillHoles(s.undistorted, c.holes, s.scratch, pool);
  if (c.bilateral) preprocess::BilateralFilter(s.undistorted, c.bilateral_config, s.scratch, pool);
  if (c.remove_flying_pixels) {
    out.flying_pixels_removed +=
        preprocess::RemoveFlyingPixels(s.undistorted, c.flying, s.scratch, pool);
  }
}

const MaskImage* CapturePipeline::Segment(const RGBDFrame& f, std::size_t sensor,
                                          const Transform3d& T_world_cam, CaptureResult& out,
                                          bool& empty) {
  const SegmentationConfig& c = config_.segmentation;
  Sensor& s = sensors_[sensor];
  const DepthImage& depth = s.undistorted;
  const MaskImage* mask = nullptr;
  s.used_mask = nullptr;
  empty = false;
  // The frame's own mask is used in place when no later step edits it (a copy of a 1280 x 720
  // mask is a tenth of the ZED Mini desk frame's segmentation time).
  const bool edited = c.z_max_m > 0 || WholeImageSegmentation(s);
  const bool mask_fits = f.mask.width() == f.depth.width() && f.mask.height() == f.depth.height();
  if (c.use_masks && !f.mask.empty() && !mask_fits) {
    out.warnings.push_back(fmt::format("camera {}: mask is {}x{} but depth is {}x{}; mask ignored",
                                       rig_.sensors[sensor].name, f.mask.width(), f.mask.height(),
                                       f.depth.width(), f.depth.height()));
  }
  if (c.use_masks && !f.mask.empty() && mask_fits) {
    if (!s.map.src_x.empty()) {
      RemapNearest(f.mask.view(), s.map, s.mask);
      mask = &s.mask;
    } else if (edited) {
      s.mask = f.mask;
      mask = &s.mask;
    } else {
      mask = &f.mask;
      s.used_mask = mask;
    }
  }
  if (c.z_max_m > 0) {
    if (mask == nullptr) {
      preprocess::ThresholdMask(depth, c.z_max_m, s.mask);
      mask = &s.mask;
    } else {
      const auto z_max = static_cast<std::uint32_t>(c.z_max_m * depth.units_per_m);
      for (std::size_t i = 0; i < depth.raw.size(); ++i) {
        if (depth.raw.data()[i] >= z_max) s.mask.data()[i] = 0;
      }
    }
  }
  if (c.background && s.background.frames() > 0) {
    if (mask == nullptr) s.mask.Resize(0, 0);  // Apply starts from "everything"
    auto fg = s.background.Apply(depth, s.mask);
    if (fg) {
      mask = &s.mask;
    } else {
      out.warnings.push_back(fmt::format("camera {}: background model not applied: {}",
                                         rig_.sensors[sensor].name, fg.error().message));
    }
  }
  if (c.remove_floor) {
    const Eigen::Vector3f up = (T_world_cam.R.transpose() * c.up_world).cast<float>();
    preprocess::FloorConfig floor = c.floor;
    floor.up_in_camera = up.normalized();
    static const MaskImage kNoMask;
    auto plane = preprocess::FitFloorPlane(depth, s.ideal, mask ? *mask : kNoMask, floor);
    if (plane) {
      if (mask == nullptr) {
        s.mask.Resize(0, 0);
        mask = &s.mask;
      }
      preprocess::RemovePlane(depth, s.ideal, *plane, floor.inlier_m, s.mask);
    }
  }
  if (c.components) {
    if (mask == nullptr) {
      s.mask.Resize(depth.width(), depth.height());
      s.mask.Fill(1);
      mask = &s.mask;
    }
    const int people =
        preprocess::LabelPeople(depth, *mask, c.component_config, s.body, component_scratch_);
    out.people = std::max(out.people, people);
    preprocess::BodyIndexToMask(s.body, s.mask);
  }
  if (mask != nullptr) {
    // Depth is 0 outside the box CleanDepth cleaned: only its pixels can be valid.
    bool any = false;
    const int x0 = std::max(s.roi.x0, 0), x1 = std::min(s.roi.x1, depth.width());
    for (int y = std::max(s.roi.y0, 0); y < std::min(s.roi.y1, depth.height()) && !any; ++y) {
      const std::uint8_t* m = mask->Row(y).data();
      const std::uint16_t* d = depth.raw.Row(y).data();
      for (int x = x0; x < x1; ++x) any |= (m[x] != 0) & (d[x] != 0);
    }
    if (!any) {
      empty = true;
      out.warnings.push_back(
          fmt::format("camera {}: the mask keeps no valid depth in this frame; it is left out",
                      rig_.sensors[sensor].name));
    }
  }
  return mask;
}

void CapturePipeline::AppendPoints(const Sensor& s, const MaskImage* mask,
                                   const Transform3d& T_world_cam, const Parallel& pool,
                                   int stride) {
  const DepthImage& depth = s.undistorted;
  const int w = depth.width(), h = depth.height();
  const PinholeIntrinsics& k = s.ideal;
  const Eigen::Matrix3f R = T_world_cam.R.cast<float>();
  const Eigen::Vector3f t = T_world_cam.t.cast<float>();
  const float to_m = 1.0f / depth.units_per_m;
  const bool hoppe = config_.method == SurfaceMethod::kHoppe;
  const bool normals = hoppe && config_.hoppe_normals == HoppeNormals::kGrid;
  const bool view_rays = hoppe && config_.hoppe_normals == HoppeNormals::kKnnSensor;
  const int pixel_step = normals ? 1 : std::max(stride, 1);  // grid normals need every pixel
  const PinholeF kf = PinholeF::From(k);
  // PinholeF::Unproject's (u - cx) / fx and (v - cy) / fy, once per column and row: the same
  // floats, without two divisions per pixel.
  ray_x_.resize(static_cast<std::size_t>(w));
  ray_y_.resize(static_cast<std::size_t>(h));
  for (int x = 0; x < w; ++x)
    ray_x_[static_cast<std::size_t>(x)] = (static_cast<float>(x) - kf.cx) / kf.fx;
  for (int y = 0; y < h; ++y)
    ray_y_[static_cast<std::size_t>(y)] = (static_cast<float>(y) - kf.cy) / kf.fy;
  const float* rx = ray_x_.data();
  const float* ry = ray_y_.data();
  const auto point = [rx, ry, to_m](int x, int y, std::uint16_t d) {
    const float z = static_cast<float>(d) * to_m;
    return Eigen::Vector3f(rx[x] * z, ry[y] * z, z);
  };
  // The point of pixel (x, y) in the camera frame and its normal; false if the pixel gives none.
  // The normal follows preprocess::GridNormal's rule (as PointExtractor's), with grazing samples
  // (a normal almost across the line of sight) dropped: they are edges, not surface.
  const auto point_at = [&](int x, int y, Eigen::Vector3f& p) {
    const std::uint16_t d = depth.raw(x, y);
    if (d == 0 || (mask != nullptr && (*mask)(x, y) == 0)) return false;
    p = point(x, y, d);
    return true;
  };
  constexpr preprocess::GridNormalRule kRule{.min_view_cos = 0.2f};
  const auto sample = [&](int x, int y, Eigen::Vector3f& p, Eigen::Vector3f& n) {
    return preprocess::GridNormal(point_at, x, y, w, h, kRule, n) && point_at(x, y, p);
  };
  // Two passes over the rows in parallel: count each row's points, then write them at their
  // offsets, so the order is the serial one (row-major) whatever the thread count. Without grid
  // normals a pixel's validity is all the count needs.
  const auto keep = [&](const std::uint16_t* d, const std::uint8_t* m, int x) {
    return (d[x] != 0) & (m == nullptr || m[x] != 0);
  };
  const auto mask_row = [&](int y) { return mask ? mask->Row(y).data() : nullptr; };
  // Depth is 0 outside the box CleanDepth cleaned: only its pixels can give points.
  const int x0 = std::max(s.roi.x0, 0), x1 = std::min(s.roi.x1, w);
  const int y0 = std::max(s.roi.y0, 0), y1 = std::min(s.roi.y1, h);
  row_count_.assign(static_cast<std::size_t>(h) + 1, 0);
  pool.For(y0, std::max(y0, y1), 16, [&](std::int64_t ya, std::int64_t yb) {
    Eigen::Vector3f p, n;
    for (auto y = static_cast<int>(ya); y < static_cast<int>(yb); ++y) {
      std::uint32_t count = 0;
      if (normals) {
        for (int x = x0; x < x1; ++x) count += sample(x, y, p, n) ? 1 : 0;
      } else if ((y - y0) % pixel_step == 0) {
        const std::uint16_t* d = depth.raw.Row(y).data();
        const std::uint8_t* m = mask_row(y);
        for (int x = x0; x < x1; x += pixel_step) count += keep(d, m, x) ? 1 : 0;
      }
      row_count_[static_cast<std::size_t>(y) + 1] = count;
    }
  });
  for (std::size_t y = 0; y < static_cast<std::size_t>(h); ++y) row_count_[y + 1] += row_count_[y];
  const std::size_t base = points_.size();
  points_.resize(base + row_count_.back());
  const bool with_normals = normals || view_rays;
  if (with_normals) normals_.resize(points_.size());
  pool.For(y0, std::max(y0, y1), 16, [&](std::int64_t ya, std::int64_t yb) {
    Eigen::Vector3f p, n;
    for (auto y = static_cast<int>(ya); y < static_cast<int>(yb); ++y) {
      std::size_t at = base + row_count_[static_cast<std::size_t>(y)];
      if (normals) {
        for (int x = x0; x < x1; ++x) {
          if (!sample(x, y, p, n)) continue;
          points_[at] = R * p + t;
          normals_[at] = R * n;
          ++at;
        }
        continue;
      }
      if ((y - y0) % pixel_step != 0) continue;
      const std::uint16_t* d = depth.raw.Row(y).data();
      const std::uint8_t* m = mask_row(y);
      for (int x = x0; x < x1; x += pixel_step) {
        if (!keep(d, m, x)) continue;
        const Eigen::Vector3f pc = point(x, y, d[x]);
        const Eigen::Vector3f pw = R * pc;
        points_[at] = pw + t;
        if (view_rays) normals_[at] = -pw.normalized();
        ++at;
      }
    }
  });
  // This camera's point spacing: the median over a few of its points of distance / focal length.
  const std::size_t added = points_.size() - base;
  if (added > 0) {
    const Eigen::Vector3f centre = t;
    const std::size_t step = std::max<std::size_t>(1, added / 63);
    axis_scratch_.clear();
    for (std::size_t i = base; i < points_.size(); i += step) {
      axis_scratch_.push_back((points_[i] - centre).norm() / kf.fx);
    }
    const auto mid = axis_scratch_.begin() + static_cast<std::ptrdiff_t>(axis_scratch_.size() / 2);
    std::nth_element(axis_scratch_.begin(), mid, axis_scratch_.end());
    point_spacing_m_ = std::max(point_spacing_m_, *mid);
  }
}

bool CapturePipeline::RobustPointBox(fusion::CropBox& box) {
  if (config_.point_box_margin_m < 0 || points_.size() < 100) return false;
  // Percentiles on a subsample: a few thousand points pin them down well enough.
  const std::size_t step = std::max<std::size_t>(1, points_.size() / 4096);
  for (int a = 0; a < 3; ++a) {
    axis_scratch_.clear();
    for (std::size_t i = 0; i < points_.size(); i += step) axis_scratch_.push_back(points_[i][a]);
    const std::size_t n = axis_scratch_.size();
    const std::size_t i_lo = n / 100, i_hi = n - 1 - n / 100;
    std::nth_element(axis_scratch_.begin(),
                     axis_scratch_.begin() + static_cast<std::ptrdiff_t>(i_lo),
                     axis_scratch_.end());
    box.lo[a] = axis_scratch_[i_lo] - config_.point_box_margin_m;
    std::nth_element(axis_scratch_.begin(),
                     axis_scratch_.begin() + static_cast<std::ptrdiff_t>(i_hi),
                     axis_scratch_.end());
    box.hi[a] = axis_scratch_[i_hi] + config_.point_box_margin_m;
  }
  return true;
}

void CapturePipeline::CropPoints(const fusion::CropBox& box) {
  const bool with_normals = !normals_.empty();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < points_.size(); ++i) {
    const Eigen::Vector3f& p = points_[i];
    if ((p.array() < box.lo.array()).any() || (p.array() > box.hi.array()).any()) continue;
    points_[kept] = p;
    if (with_normals) normals_[kept] = normals_[i];
    ++kept;
  }
  points_.resize(kept);
  if (with_normals) normals_.resize(kept);
}

Status CapturePipeline::LearnBackground(const FrameSet& set) {
  const Parallel serial(1);
  CaptureResult ignored;
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= sensors_.size() || f.depth.raw.empty()) continue;
    Sensor& s = sensors_[f.sensor_id];
    CleanDepth(f, s, serial, ignored, false);  // the model learns the whole image
    TELEMESH_RETURN_IF_ERROR(s.background.Learn(s.undistorted));
  }
  return {};
}

void CapturePipeline::Restart() {
  if (config_.method != SurfaceMethod::kOrganized) volume_.Clear();
  points_.clear();
  normals_.clear();
  point_spacing_m_ = 0;
}

CaptureResult CapturePipeline::Process(const FrameSet& set, const Parallel& pool,
                                       const Transform3d& T_world_rig) {
  CaptureResult out;
  Process(set, pool, out, T_world_rig);
  return out;
}

void CapturePipeline::Process(const FrameSet& set, const Parallel& pool, CaptureResult& out,
                              const Transform3d& T_world_rig) {
  out.Clear();
  Restart();
  per_frame_ = true;
  FuseCameras(set, pool, T_world_rig, out);
  FinishMesh(pool, out, true);
  per_frame_ = false;
}

void CapturePipeline::Accumulate(const FrameSet& set, const Parallel& pool,
                                 const Transform3d& T_world_rig, CaptureResult& stats) {
  FuseCameras(set, pool, T_world_rig, stats);
}

CaptureResult CapturePipeline::MeshAccumulated(const Parallel& pool) {
  CaptureResult out;
  FinishMesh(pool, out, false);  // the frames' colour images are gone by now
  Restart();
  return out;
}

void CapturePipeline::FuseCameras(const FrameSet& set, const Parallel& pool,
                                  const Transform3d& T_world_rig, CaptureResult& out) {
  const SurfaceMethod method = config_.method;
  seen_.assign(sensors_.size(), 0);
  color_views_.clear();
  frame_inputs_.clear();
  occupancy_views_.clear();
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= sensors_.size()) {
      out.warnings.push_back(fmt::format("frame for sensor {}: the rig has only {} sensors",
                                         f.sensor_id, sensors_.size()));
      continue;
    }
    const SensorCalibration& cal = rig_.sensors[f.sensor_id];
    if (f.depth.raw.empty()) {
      out.warnings.push_back(fmt::format("camera {}: empty depth image", cal.name));
      continue;
    }
    if (f.depth.width() != cal.depth_camera.intrinsics.width ||
        f.depth.height() != cal.depth_camera.intrinsics.height) {
      out.warnings.push_back(fmt::format(
          "camera {}: depth is {}x{} but its calibration is {}x{}", cal.name, f.depth.width(),
          f.depth.height(), cal.depth_camera.intrinsics.width, cal.depth_camera.intrinsics.height));
      continue;
    }
    seen_[f.sensor_id] = 1;
    const double skew_ms = std::abs(static_cast<double>(f.t_capture_ns - set.t_ns)) * 1e-6;
    if (set.t_ns != 0 && skew_ms > config_.sync_tolerance_ms) {
      out.warnings.push_back(fmt::format(
          "camera {}: captured {:.1f} ms from the frame set's time (tolerance {:.1f} ms)", cal.name,
          skew_ms, config_.sync_tolerance_ms));
    }
    Sensor& s = sensors_[f.sensor_id];
    const Transform3d T_world_cam = T_world_rig * cal.T_rig_depth;

    auto t0 = Clock::now();
    CleanDepth(f, s, pool, out, true);
    auto t1 = Clock::now();
    bool empty = false;
    const MaskImage* mask = Segment(f, f.sensor_id, T_world_cam, out, empty);
    auto t2 = Clock::now();
    out.times.undistort_ms += Ms(t0, t1);
    out.times.depth_cleanup_ms += Ms(t0, t1);
    out.times.segment_ms += Ms(t1, t2);
    if (empty) continue;
    switch (method) {
      case SurfaceMethod::kTsdf: {
        const fusion::DepthFrameInput input{.depth = &s.undistorted,
                                            .intrinsics = s.ideal,
                                            .T_world_cam = T_world_cam,
                                            .mask = mask,
                                            .carve_masked = config_.carve_background};
        if (!per_frame_) {
          (void)volume_.Integrate(input, pool);
          break;
        }
        // Fused with the others after the loop. A second frame of the same sensor has replaced
        // the first one's buffers: it takes the first one's place.
        const auto same = std::find_if(frame_inputs_.begin(), frame_inputs_.end(),
                                       [&](const auto& in) { return in.depth == input.depth; });
        if (same != frame_inputs_.end()) {
          *same = input;
        } else {
          frame_inputs_.push_back(input);
        }
        break;
      }
      case SurfaceMethod::kOrganized:
        meshing::AppendDepthGridMesh(s.undistorted, s.ideal, T_world_cam, mask, config_.organized,
                                     static_cast<std::uint8_t>(f.sensor_id), out.mesh,
                                     organized_scratch_);
        break;
      case SurfaceMethod::kOccupancy:
        if (per_frame_) {
          // Quantized straight from the depth in FinishMesh; a sample of the points gives the
          // crop box and the point spacing.
          occupancy_views_.push_back({.depth = &s.undistorted,
                                      .mask = mask,
                                      .intrinsics = s.ideal,
                                      .T_world_cam = T_world_cam,
                                      .x0 = s.roi.x0,
                                      .y0 = s.roi.y0,
                                      .x1 = s.roi.x1,
                                      .y1 = s.roi.y1});
          AppendPoints(s, mask, T_world_cam, pool, kOccupancySampleStride);
          break;
        }
        AppendPoints(s, mask, T_world_cam, pool);
        break;
      case SurfaceMethod::kHoppe:
        AppendPoints(s, mask, T_world_cam, pool);
        break;
    }
    const double fuse_ms = Ms(t2, Clock::now());
    out.times.fuse_ms += fuse_ms;
    if (method == SurfaceMethod::kOrganized) out.times.triangulate_ms += fuse_ms;
    ++out.cameras_used;
    if (config_.vertex_colors && !f.color.empty() &&
        f.color.width() == cal.color_camera.intrinsics.width &&
        f.color.height() == cal.color_camera.intrinsics.height) {
      color_views_.push_back({.color = &f.color,
                              .color_camera = &cal.color_camera,
                              .T_world_color = T_world_cam * cal.T_color_depth.Inverse(),
                              .depth = &s.undistorted,
                              .depth_intrinsics = s.ideal,
                              .T_world_depth = T_world_cam,
                              .camera_index = static_cast<std::uint8_t>(f.sensor_id)});
    }
  }
  if (per_frame_ && method == SurfaceMethod::kTsdf) {
    const auto t_fuse = Clock::now();
    const Status fused = frame_volume_.Fuse(frame_inputs_, pool);
    if (!fused) out.warnings.push_back(fmt::format("tsdf: {}", fused.error().message));
    out.times.fuse_ms += Ms(t_fuse, Clock::now());
  }
  for (std::size_t i = 0; i < sensors_.size(); ++i) {
    if (!seen_[i]) {
      out.warnings.push_back(
          fmt::format("camera {}: no frame in this set; meshing without it", rig_.sensors[i].name));
    }
  }
}

void CapturePipeline::FinishMesh(const Parallel& pool, CaptureResult& out, bool texture) {
  const SurfaceMethod method = config_.method;
  const auto t_volume = Clock::now();
  // The per-frame tsdf, or occupancy in Process, are meshed from frame_volume_.
  bool mesh_frame_volume = per_frame_ && method == SurfaceMethod::kTsdf;
  if (method == SurfaceMethod::kOccupancy || method == SurfaceMethod::kHoppe) {
    // Occupancy leaves the points outside the box out as it quantizes them; hoppe's passes need
    // them gone first.
    fusion::CropBox box;
    const bool crop = RobustPointBox(box);
    if (crop && method == SurfaceMethod::kHoppe) CropPoints(box);
    out.points = points_.size();
    std::string error;
    const auto note = [&error](const auto& result) {
      if (!result) error = result.error().message;
      return result.has_value();
    };
    if (method == SurfaceMethod::kOccupancy) {
      const bool sparse =
          config_.adapt_occupancy && point_spacing_m_ > 0.8f * volume_.config().voxel_m;
      const fusion::OccupancyConfig& occupancy =
          sparse ? config_.sparse_occupancy : config_.occupancy;
      const std::span<const fusion::OccupancyView> views(occupancy_views_);
      if (per_frame_ && crop && occupancy.smoothing_passes == 1) {
        // Into the per-frame volume's layout, which marching cubes reads fastest.
        note(fusion::BuildOccupancyVolume(views, occupancy, frame_volume_, point_scratch_, pool,
                                          box));
        mesh_frame_volume = true;
      } else if (per_frame_) {
        note(fusion::BuildOccupancyVolume(views, occupancy, volume_, point_scratch_, pool,
                                          crop ? &box : nullptr));
      } else {
        note(fusion::BuildOccupancyVolume(points_, occupancy, volume_, point_scratch_, pool,
                                          crop ? &box : nullptr));
      }
      out.points = point_scratch_.points_used;
    } else if (config_.hoppe_normals == HoppeNormals::kGrid) {
      note(fusion::BuildHoppeVolume(points_, normals_, config_.hoppe, volume_, point_scratch_));
    } else if (note(preprocess::EstimateTangentPlanes(points_, config_.tangent_planes, pool,
                                                      tangent_scratch_, plane_centres_,
                                                      plane_normals_))) {
      if (config_.hoppe_normals == HoppeNormals::kKnnTree) {
        preprocess::OrientNormalsByTree(
            points_, plane_normals_, config_.segmentation.up_world.cast<float>(), tangent_scratch_);
      } else {
        for (std::size_t i = 0; i < plane_normals_.size(); ++i) {
          if (plane_normals_[i].dot(normals_[i]) < 0) plane_normals_[i] = -plane_normals_[i];
        }
      }
      note(fusion::BuildHoppeVolume(plane_centres_, plane_normals_, config_.hoppe, volume_,
                                    point_scratch_));
    }
    if (!error.empty()) {
      out.warnings.push_back(fmt::format("{}: {}", SurfaceMethodName(method), error));
    }
  }
  const auto t_mesh = Clock::now();
  out.times.fuse_ms += Ms(t_volume, t_mesh);
  const CleanupConfig& c = config_.cleanup;
  const bool reshape = c.taubin_iterations > 0 || c.target_triangles > 0;
  // Component removal without reshaping compacts the mesh (unused vertices go with it).
  const bool compacts = c.min_component_triangles > 0 && !reshape;
  if (method != SurfaceMethod::kOrganized) {
    meshing::MarchingCubesConfig mc;
    mc.colors = false;
    mc.normals = false;
    mc.drop_unused_vertices = !compacts;
    if (mesh_frame_volume) {
      meshing::ExtractMesh(frame_volume_, pool, mc, extract_scratch_, out.mesh);
      out.blocks = frame_volume_.num_blocks();
    } else {
      meshing::ExtractMesh(volume_, pool, {}, mc, extract_scratch_, out.mesh);
      out.blocks = volume_.num_blocks();
    }
  } else if (config_.stitch) {
    meshing::StitchCameraBoundaries(out.mesh, config_.stitch_config, stitch_scratch_);
  }
  const auto t_clean = Clock::now();
  out.times.mesh_ms = Ms(t_mesh, t_clean);
  if (method == SurfaceMethod::kOrganized) out.times.stitch_ms = out.times.mesh_ms;
  if (compacts) {
    // Normals depend only on each vertex's own triangles, all in one component: found beside the
    // components (two tasks), then compacted with the vertices that stay.
    meshing::ComponentStats found;
    pool.For(0, 2, 1, [&](std::int64_t t0, std::int64_t t1) {
      for (std::int64_t task = t0; task < t1; ++task) {
        if (task == 0) {
          found = meshing::FindComponents(out.mesh, c.min_component_triangles, mesh_scratch_);
        } else {
          out.mesh.ComputeVertexNormals();
        }
      }
    });
    out.components =
        meshing::DropSmallComponents(out.mesh, c.min_component_triangles, found, mesh_scratch_);
  } else {
    if (c.min_component_triangles > 0) {
      out.components =
          meshing::RemoveSmallComponents(out.mesh, c.min_component_triangles, mesh_scratch_);
    }
    if (c.taubin_iterations > 0) {
      meshing::TaubinSmooth(out.mesh, {.iterations = c.taubin_iterations}, mesh_scratch_);
    }
    if (c.target_triangles > 0) {
      // Open borders stay unlocked: a person mesh has many, and locking them stalls the budget.
      meshing::Decimate(out.mesh,
                        {.target_triangles = c.target_triangles,
                         .max_error = 0.02f,
                         .lock_border = false,
                         .sloppy = c.sloppy_decimation},
                        mesh_scratch_);
    }
    ComputeVertexNormals(out.mesh, pool, mesh_scratch_.normal_sums);
  }
  const auto t_texture = Clock::now();
  out.times.cleanup_ms = Ms(t_clean, t_texture);
  if (texture && !color_views_.empty() && !out.mesh.empty()) {
    out.texturing =
        texture::ApplyTexture(out.mesh, color_views_, config_.texture, config_.vertex_color,
                              tile_layout_, pool, out.texture, texture_scratch_);
    if (!out.texturing.warning.empty()) out.warnings.push_back(out.texturing.warning);
    out.times.texture_ms = Ms(t_texture, Clock::now());
  }
}

}  // namespace telemesh::pipeline
