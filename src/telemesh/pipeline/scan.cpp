#include "telemesh/pipeline/scan.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

#include <fmt/format.h>

namespace telemesh::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

double ScanElapsedMs(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The raycast's images become the tracker's model: its camera-frame points and normals are swapped
// in (not copied; Raycast writes every pixel of the buffers it gets back next frame), with a grey
// level where the map has a point: the previous frame's (`frame_intensity`, on the same grid) or
// the map's colour.
void ToModelView(fusion::RaycastImages& ray, const PinholeIntrinsics& K,
                 const Transform3d& T_world_ref, bool intensity,
                 const Image<float>* frame_intensity, const Parallel& pool,
                 tracking::ModelView& out) {
  out.T_world_ref = T_world_ref;
  out.intrinsics = K;
  if (!intensity || (frame_intensity == nullptr && ray.color.empty())) {
    out.intensity = Image<float>();
  } else {
    const int w = ray.points.width(), h = ray.points.height();
    out.intensity.Resize(w, h);
    pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
      for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
        for (int x = 0; x < w; ++x) {
          const bool hit = std::isfinite(ray.points(x, y).z());
          out.intensity(x, y) = !hit ? std::numeric_limits<float>::quiet_NaN()
                                : frame_intensity != nullptr ? (*frame_intensity)(x, y)
                                                             : tracking::Intensity(ray.color(x, y));
        }
      }
    });
  }
  std::swap(out.points, ray.points);
  std::swap(out.normals, ray.normals);
}

// The intrinsics of the same camera on a grid `s` times coarser (pixel centres at integers).
PinholeIntrinsics Downscaled(const PinholeIntrinsics& K, int s) {
  if (s <= 1) return K;
  PinholeIntrinsics k = K;
  const double f = 1.0 / s;
  k.width = K.width / s;
  k.height = K.height / s;
  k.fx = K.fx * f;
  k.fy = K.fy * f;
  k.cx = (K.cx + 0.5) * f - 0.5;
  k.cy = (K.cy + 0.5) * f - 0.5;
  return k;
}

// The grey level of `color` averaged over s x s pixels onto `out` (w x h).
void GreyDownscaled(const ColorImage& color, int s, int w, int h, const Parallel& pool,
                    Image<float>& out) {
  out.Resize(w, h);
  const float norm = 1.0f / static_cast<float>(s * s);
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < w; ++x) {
        float sum = 0;
        for (int dy = 0; dy < s; ++dy)
          for (int dx = 0; dx < s; ++dx) sum += tracking::Intensity(color(s * x + dx, s * y + dy));
        out(x, y) = sum * norm;
      }
    }
  });
}

}  // namespace

ScanPipeline::ScanPipeline(const ScanConfig& config, const PinholeIntrinsics& K,
                           const Parallel& pool)
    : config_(config),
      K_(K),
      pool_(&pool),
      map_(config.tsdf),
      tracker_(
          [&] {
            tracking::TrackingConfig t = config.tracking;
            if (!config.color) t.photometric_weight = 0;
            return t;
          }(),
          pool),
      keyframes_(config.keyframes),
      K_model_(Downscaled(K, std::clamp(config.raycast_downscale, 1, 2))),
      loop_(config.loop, pool) {}

Expected<ScanFrameResult> ScanPipeline::Process(const DepthImage& depth, const ColorImage& color,
                                                const std::optional<Transform3d>& T_world_cam) {
  if (depth.width() != K_.width || depth.height() != K_.height) {
    return Unexpected(ErrorCode::kInvalidArgument,
                      fmt::format("scan: frame {}: depth is {}x{}, the camera's intrinsics {}x{}",
                                  frames_, depth.width(), depth.height(), K_.width, K_.height));
  }
  const bool with_color = config_.color && !color.empty();
  if (with_color && (color.width() != depth.width() || color.height() != depth.height())) {
    return Unexpected(
        ErrorCode::kInvalidArgument,
        fmt::format("scan: frame {}: colour is {}x{}, not registered to the {}x{} depth", frames_,
                    color.width(), color.height(), depth.width(), depth.height()));
  }
  const bool first = trajectory_.empty() && !resume_pose_;
  if ((first || !config_.track) && !T_world_cam) {
    return Unexpected(
        ErrorCode::kInvalidArgument,
        fmt::format("scan: frame {} needs a pose ({})", frames_,
                    first ? "the first frame sets the map's origin" : "tracking is off"));
  }
  ScanFrameResult r;
  const Transform3d T_previous = trajectory_.empty()
                                     ? resume_pose_.value_or(T_world_cam.value_or(Transform3d()))
                                     : trajectory_.back();
  r.T_world_cam = T_world_cam.value_or(T_previous);
  if (swap_) {
    // Blocks near the camera come back before it raycasts or integrates there.
    if (auto st = UpdateSwap(r.T_world_cam); !st) {
      return Unexpected(st.error());
    }
  }
  bool fuse = true;
  if (!first && config_.track) {
    const Transform3d T_last = T_previous;
    // Constant velocity: the last frame-to-frame motion, applied once more in the camera frame.
    Transform3d T_guess = T_last;
    if (config_.constant_velocity && trajectory_.size() >= 2 && last_tracked_)
      T_guess = T_last * (trajectory_[trajectory_.size() - 2].Inverse() * T_last);
    auto t0 = Clock::now();
    fusion::RaycastConfig rc;
    rc.min_depth_m = config_.tsdf.min_depth_m;
    rc.max_depth_m = config_.tsdf.max_depth_m;
    fusion::Raycast(map_, K_model_, T_last, *pool_, ray_, rc);
    const bool frame_grey = with_color && config_.previous_frame_intensity && have_prev_intensity_;
    ToModelView(ray_, K_model_, T_last, with_color, frame_grey ? &prev_intensity_ : nullptr, *pool_,
                model_);
    r.raycast_ms = ScanElapsedMs(t0);
    t0 = Clock::now();
    depth.ToMetres(depth_m_);
    // Only what the map can hold is tracked against it: depth outside the fused range has no
    // model to meet and would count as outliers.
    {
      const float lo = config_.tsdf.min_depth_m, hi = config_.tsdf.max_depth_m;
      pool_->For(0, depth_m_.height(), 32, [&](std::int64_t y0, std::int64_t y1) {
        for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
          for (float& z : depth_m_.Row(y)) {
            if (z < lo || z > hi) z = 0;
          }
        }
      });
    }
    tracking::TrackingInput in;
    in.depth_m = depth_m_.view();
    if (with_color) in.color = color.view();
    in.intrinsics = K_;
    r.track = tracker_.Track(in, model_, T_world_cam.value_or(T_guess));
    if (!r.track.ok && keyframes_.size() > 0) {
      tracking::TrackResult again = tracker_.Relocalise(in, keyframes_, T_last);
      if (again.ok) {
        r.track = std::move(again);
        r.relocalised = true;
      }
    }
    r.track_ms = ScanElapsedMs(t0);
    r.T_world_cam = r.track.ok ? r.track.T_world_cam : T_last;
    fuse = r.track.ok;
    last_tracked_ = fuse;
    if (!fuse) ++lost_;
    // A keyframe is the map's view where the camera has just been tracked well.
    if (fuse && keyframes_.ShouldAdd(r.T_world_cam)) keyframes_.Add(model_);
  }
  if (with_color && config_.previous_frame_intensity && config_.track) {
    const auto t0 = Clock::now();
    GreyDownscaled(color, std::max(1, K_.width / K_model_.width), K_model_.width, K_model_.height,
                   *pool_, prev_intensity_);
    have_prev_intensity_ = fuse;
    r.track_ms += ScanElapsedMs(t0);
  }
  if (fuse) {
    const auto t0 = Clock::now();
    fusion::DepthFrameInput in;
    in.depth = &depth;
    in.color = with_color ? &color : nullptr;
    in.intrinsics = K_;
    in.T_world_cam = r.T_world_cam;
    const std::vector<fusion::BlockIndex> touched = map_.Integrate(in, *pool_);
    r.integrate_ms = ScanElapsedMs(t0);
    r.dirty_blocks = touched.size();
    dirty_.insert(dirty_.end(), touched.begin(), touched.end());
    r.fused = true;
  }
  trajectory_.push_back(r.T_world_cam);
  if (config_.loop_closure && config_.track) {
    const auto t0 = Clock::now();
    if (first) depth.ToMetres(depth_m_);
    tracking::TrackingInput in;
    in.depth_m = depth_m_.view();
    if (with_color) in.color = color.view();
    in.intrinsics = K_;
    LoopClosure(in, depth, with_color ? &color : nullptr, fuse, r);
    if (swap_error_) {
      Error e = std::move(*swap_error_);
      swap_error_.reset();
      return Unexpected(std::move(e));
    }
    r.T_world_cam = trajectory_.back();
    r.loop_ms = ScanElapsedMs(t0);
  }
  ++frames_;
  if (config_.mesh_every > 0 && frames_ % config_.mesh_every == 0) {
    const auto t0 = Clock::now();
    r.delta = FlushMesh();
    r.mesh_ms = ScanElapsedMs(t0);
  }
  return r;
}

void ScanPipeline::LoopClosure(const tracking::TrackingInput& in, const DepthImage& depth,
                               const ColorImage* color, bool fused, ScanFrameResult& r) {
  const Transform3d T = trajectory_.back();
  // Odometry: a new keyframe is a node tied to the last one by the tracked motion between them.
  // (Lost frames add none: their pose is a guess.)
  bool new_node = false;
  if (graph_.num_nodes() == 0 || (fused && loop_.ShouldAdd(T))) {
    const int node = graph_.AddNode(T);
    if (node > 0) {
      tracking::PoseGraphEdge e;
      e.from = node - 1;
      e.to = node;
      e.T_from_to = graph_.pose(node - 1).Inverse() * T;
      const double sr = config_.odometry_sigma_deg * std::numbers::pi / 180.0;
      const double st = config_.odometry_sigma_m;
      e.information.diagonal() << 1 / (sr * sr), 1 / (sr * sr), 1 / (sr * sr), 1 / (st * st),
          1 / (st * st), 1 / (st * st);
      graph_.AddEdge(e);
    }
    loop_.Add(in.depth_m, in.color, K_, T);
    new_node = true;
  }
  const int node = static_cast<int>(graph_.num_nodes()) - 1;
  StoredFrame& f = stored_.emplace_back();
  f.node = node;
  f.T_node_cam = graph_.pose(node).Inverse() * T;
  if (fused && config_.max_stored_frames > 0) {
    f.depth = depth;
    if (color != nullptr) {
      const int w = color->width() / 2, h = color->height() / 2;
      f.color_half.Resize(w, h);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) f.color_half(x, y) = (*color)(2 * x, 2 * y);
    }
    if (++stored_depths_ > config_.max_stored_frames) {
      // The oldest stored frame stays in the map where it was fused.
      while (stored_[oldest_stored_].depth.width() == 0) ++oldest_stored_;
      stored_[oldest_stored_].depth = DepthImage();
      stored_[oldest_stored_].color_half = ColorImage();
      --stored_depths_;
    }
  }
  if (!new_node) return;
  std::vector<Transform3d> poses(graph_.num_nodes());
  for (std::size_t i = 0; i < poses.size(); ++i) poses[i] = graph_.pose(static_cast<int>(i));
  const std::optional<tracking::LoopMatch> match = loop_.Detect(node, in, poses);
  if (!match) return;
  tracking::PoseGraphEdge e;
  e.from = match->match;
  e.to = match->query;
  e.T_from_to = match->T_match_query;
  e.robust = true;
  const double sr = config_.loop_sigma_deg * std::numbers::pi / 180.0;
  const double st = config_.loop_sigma_m;
  e.information.diagonal() << 1 / (sr * sr), 1 / (sr * sr), 1 / (sr * sr), 1 / (st * st),
      1 / (st * st), 1 / (st * st);
  graph_.AddEdge(e);
  graph_.Optimise(config_.pose_graph);
  ++loop_closures_;
  r.loop_closed = true;
  // Every frame follows its keyframe.
  std::vector<Transform3d> old_poses = trajectory_;
  for (std::size_t i = 0; i < stored_.size(); ++i)
    trajectory_[i] = graph_.pose(stored_[i].node) * stored_[i].T_node_cam;
  r.reintegrated = Reintegrate(old_poses);
  // The relocalisation keyframes are raycasts of the map before it moved.
  keyframes_.Clear();
}

std::size_t ScanPipeline::Reintegrate(const std::vector<Transform3d>& old_poses) {
  const double max_rot = config_.reintegrate_rotation_deg * std::numbers::pi / 180.0;
  std::size_t moved = 0;
  for (std::size_t i = 0; i < stored_.size(); ++i) {
    const StoredFrame& f = stored_[i];
    if (f.depth.width() == 0) continue;
    if (TranslationDistance(old_poses[i], trajectory_[i]) < config_.reintegrate_translation_m &&
        RotationAngleRad(old_poses[i], trajectory_[i]) < max_rot)
      continue;
    if (swap_) {
      // The blocks this frame reaches, at both poses, come back from disk first.
      for (const Transform3d* T :
           {&old_poses[i], static_cast<const Transform3d*>(&trajectory_[i])}) {
        auto n = swap_->SwapIn(map_, T->t.cast<float>(), swap_radius_m_);
        if (!n) {
          swap_error_ = n.error();
          return moved;
        }
      }
      swapped_in_at_ = swapped_out_at_ =
          Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    }
    fusion::DepthFrameInput in;
    in.depth = &f.depth;
    in.intrinsics = K_;
    in.T_world_cam = old_poses[i];
    const std::vector<fusion::BlockIndex> out = map_.Deintegrate(in, *pool_);
    dirty_.insert(dirty_.end(), out.begin(), out.end());
    if (!f.color_half.empty()) {
      // Colour back at full size by pixel repetition (its averages were not taken out).
      color_full_.Resize(f.depth.width(), f.depth.height());
      for (int y = 0; y < color_full_.height(); ++y)
        for (int x = 0; x < color_full_.width(); ++x)
          color_full_(x, y) = f.color_half(std::min(x / 2, f.color_half.width() - 1),
                                           std::min(y / 2, f.color_half.height() - 1));
      in.color = &color_full_;
    }
    in.T_world_cam = trajectory_[i];
    const std::vector<fusion::BlockIndex> back = map_.Integrate(in, *pool_);
    dirty_.insert(dirty_.end(), back.begin(), back.end());
    ++moved;
  }
  return moved;
}

meshing::BlockMeshDelta ScanPipeline::FlushMesh() {
  std::sort(dirty_.begin(), dirty_.end());
  dirty_.erase(std::unique(dirty_.begin(), dirty_.end()), dirty_.end());
  meshing::BlockMeshDelta delta = meshes_.Update(map_, dirty_, *pool_);
  dirty_.clear();
  return delta;
}

float ScanPipeline::MinSwapRadius() const {
  // The farthest a measurement can be from the camera: max depth along the axis, at the image
  // corner's ray.
  const double cx = std::max(K_.cx + 0.5, K_.width - 0.5 - K_.cx) / K_.fx;
  const double cy = std::max(K_.cy + 0.5, K_.height - 0.5 - K_.cy) / K_.fy;
  const float reach =
      config_.tsdf.max_depth_m * static_cast<float>(std::sqrt(1 + cx * cx + cy * cy));
  return reach + config_.tsdf.truncation_m + 0.75f;
}

Status ScanPipeline::EnableSwap(const std::filesystem::path& path, float radius_m,
                                float hysteresis_m) {
  const float need = MinSwapRadius();
  if (!(radius_m >= need)) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("scan: a swap radius of {} m does not cover the depth range: it "
                    "must be at least {:.2f} m (the farthest depth + truncation + 0.75 m)",
                    radius_m, need));
  }
  TELEMESH_ASSIGN_OR_RETURN(fusion::BlockSwap swap, fusion::BlockSwap::Create(path));
  swap_.emplace(std::move(swap));
  swap_radius_m_ = radius_m;
  swap_hysteresis_m_ = std::max(0.0f, hysteresis_m);
  swapped_in_at_ = swapped_out_at_ =
      Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  return {};
}

// Swap in (within the radius) whenever the camera has moved 0.25 m since the last time, and out
// (beyond the radius plus the hysteresis) likewise: a frame integrates only blocks within max
// depth + truncation + a block of the camera, which the radius covers with 0.25 m to spare.
Status ScanPipeline::UpdateSwap(const Transform3d& T_world_cam) {
  constexpr double kStep = 0.25;
  const Eigen::Vector3d c = T_world_cam.t;
  if (!((c - swapped_in_at_).norm() < kStep)) {
    if (auto n = swap_->SwapIn(map_, c.cast<float>(), swap_radius_m_); !n)
      return Unexpected(n.error());
    swapped_in_at_ = c;
  }
  if (!((c - swapped_out_at_).norm() < kStep)) {
    auto n = swap_->SwapOut(map_, c.cast<float>(), swap_radius_m_ + swap_hysteresis_m_);
    if (!n) return Unexpected(n.error());
    swapped_out_at_ = c;
  }
  return {};
}

Status ScanPipeline::Resume(fusion::TsdfVolume map, const Transform3d& T_world_cam) {
  if (!trajectory_.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "scan: a map can be resumed only before the "
                     "first frame");
  }
  if (std::abs(map.config().voxel_m - config_.tsdf.voxel_m) > 1e-6f) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("scan: the saved map has {} m voxels, this scan {} m",
                                 map.config().voxel_m, config_.tsdf.voxel_m));
  }
  map_ = std::move(map);
  dirty_.clear();
  for (std::size_t i = 0; i < map_.num_blocks(); ++i) dirty_.push_back(map_.block(i).index);
  resume_pose_ = T_world_cam;
  return {};
}

}  // namespace telemesh::pipeline
