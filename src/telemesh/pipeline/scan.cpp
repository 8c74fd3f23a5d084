#include "telemesh/pipeline/scan.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

#include <fmt/format.h>

namespace telemesh::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

double ScanElapsedMs(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The raycast's images become the tracker's model: its camera-frame points and normals are swapped
// in (not copied; Raycast writes every pixel of the buffers it gets back next frame), with the
// colour's grey level where the map has colour.
void ToModelView(fusion::RaycastImages& ray, const PinholeIntrinsics& K,
                 const Transform3d& T_world_ref, bool intensity, const Parallel& pool,
                 tracking::ModelView& out) {
  out.T_world_ref = T_world_ref;
  out.intrinsics = K;
  if (!intensity || ray.color.empty()) {
    out.intensity = Image<float>();
  } else {
    const int w = ray.color.width(), h = ray.color.height();
    out.intensity.Resize(w, h);
    pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
      for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
        for (int x = 0; x < w; ++x) {
          out.intensity(x, y) = std::isfinite(ray.points(x, y).z())
                                    ? tracking::Intensity(ray.color(x, y))
                                    : std::numeric_limits<float>::quiet_NaN();
        }
      }
    });
  }
  std::swap(out.points, ray.points);
  std::swap(out.normals, ray.normals);
}

}  // namespace

ScanPipeline::ScanPipeline(const ScanConfig& config, const PinholeIntrinsics& K,
                           const Parallel& pool)
    : config_(config),
      K_(K),
      K_model_([&] {
        const int s = std::clamp(config.model_stride, 1, 2);
        PinholeIntrinsics k = K;
        k.width = K.width / s;
        k.height = K.height / s;
        k.fx = K.fx / s;
        k.fy = K.fy / s;
        k.cx = (K.cx + 0.5) / s - 0.5;
        k.cy = (K.cy + 0.5) / s - 0.5;
        return k;
      }()),
      pool_(&pool),
      map_(config.tsdf),
      tracker_(
          [&] {
            tracking::TrackingConfig t = config.tracking;
            if (!config.color) t.photometric_weight = 0;
            return t;
          }(),
          pool),
      keyframes_(config.keyframes) {}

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
    if (auto st = UpdateSwap(trajectory_.empty() ? r.T_world_cam : T_previous); !st) {
      return Unexpected(st.error());
    }
  }
  bool fuse = true;
  if (!first && config_.track) {
    const Transform3d T_last = T_previous;
    auto t0 = Clock::now();
    fusion::RaycastConfig rc;
    rc.min_depth_m = config_.tsdf.min_depth_m;
    rc.max_depth_m = config_.tsdf.max_depth_m;
    fusion::Raycast(map_, K_model_, T_last, *pool_, ray_, rc);
    ToModelView(ray_, K_model_, T_last, with_color, *pool_, model_);
    r.raycast_ms = ScanElapsedMs(t0);
    t0 = Clock::now();
    depth.ToMetres(depth_m_);
    tracking::TrackingInput in;
    in.depth_m = depth_m_.view();
    if (with_color) in.color = color.view();
    in.intrinsics = K_;
    r.track = tracker_.Track(in, model_, T_world_cam.value_or(T_last));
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
    if (!fuse) ++lost_;
    // A keyframe is the map's view where the camera has just been tracked well.
    if (fuse && keyframes_.ShouldAdd(r.T_world_cam)) keyframes_.Add(model_);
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
  ++frames_;
  trajectory_.push_back(r.T_world_cam);
  if (config_.mesh_every > 0 && frames_ % config_.mesh_every == 0) {
    const auto t0 = Clock::now();
    r.delta = FlushMesh();
    r.mesh_ms = ScanElapsedMs(t0);
  }
  return r;
}

meshing::BlockMeshDelta ScanPipeline::FlushMesh() {
  std::sort(dirty_.begin(), dirty_.end());
  dirty_.erase(std::unique(dirty_.begin(), dirty_.end()), dirty_.end());
  meshing::BlockMeshDelta delta = meshes_.Update(map_, dirty_, *pool_);
  dirty_.clear();
  return delta;
}

Status ScanPipeline::EnableSwap(const std::filesystem::path& path, float radius_m) {
  const float need = config_.tsdf.max_depth_m + config_.tsdf.truncation_m + 0.75f;
  if (!(radius_m >= need)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("scan: a swap radius of {} m does not cover the depth range: it "
                                 "must be at least {:.2f} m (max depth + truncation + 0.75 m)",
                                 radius_m, need));
  }
  TELEMESH_ASSIGN_OR_RETURN(fusion::BlockSwap swap, fusion::BlockSwap::Create(path));
  swap_.emplace(std::move(swap));
  swap_radius_m_ = radius_m;
  swapped_in_at_ = swapped_out_at_ =
      Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  return {};
}

// Swap in (within the radius) whenever the camera has moved 0.25 m since the last time, and out
// (beyond the radius plus 1 m of hysteresis) likewise: a frame integrates only blocks within max
// depth + truncation + a block of the camera, which the radius covers with 0.25 m to spare.
Status ScanPipeline::UpdateSwap(const Transform3d& T_world_cam) {
  constexpr double kStep = 0.25, kHysteresis = 1.0;
  const Eigen::Vector3d c = T_world_cam.t;
  if (!((c - swapped_in_at_).norm() < kStep)) {
    if (auto n = swap_->SwapIn(map_, c.cast<float>(), swap_radius_m_); !n)
      return Unexpected(n.error());
    swapped_in_at_ = c;
  }
  if (!((c - swapped_out_at_).norm() < kStep)) {
    auto n =
        swap_->SwapOut(map_, c.cast<float>(), swap_radius_m_ + static_cast<float>(kHysteresis));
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
