#include "telemesh/registration/rig_calibration.hpp"

#include <algorithm>

#include "telemesh/preprocess/depth_filter.hpp"

namespace telemesh::registration {

MultiViewConfig ToMultiViewConfig(const RigCalibrationConfig& c) {
  MultiViewConfig m;
  m.tau = c.tau;
  m.max_rounds = c.max_rounds;
  m.icp.max_iterations = c.max_iterations;
  m.icp.max_distance_m = c.max_distance_m;
  m.residual_distance_m = std::max(c.min_distance_m, 0.03);
  if (c.method == CalibrationMethod::kPublished) {
    m.reference = -1;
    m.icp.kernel = RobustKernel::kNone;
    m.icp.min_distance_m = c.max_distance_m;
    m.icp.max_normal_angle_deg = 180;
  } else {
    m.reference = c.reference;
    m.icp.kernel = RobustKernel::kTukey;
    m.icp.kernel_sigmas = 4.685;
    m.icp.min_distance_m = c.min_distance_m;
    m.icp.max_normal_angle_deg = 45;
    m.icp.kernel_min_fraction = 0.5;
    m.icp.prior_ratio = c.prior_ratio;
  }
  return m;
}

RigCalibrator::RigCalibrator(const Rig& rig, const RigCalibrationConfig& config)
    : RigCalibrator(rig, config, ToMultiViewConfig(config)) {}

RigCalibrator::RigCalibrator(const Rig& rig, const RigCalibrationConfig& config,
                             const MultiViewConfig& multi_view)
    : rig_(rig), config_(config), multi_view_(multi_view) {
  extractors_.reserve(rig.size());
  for (const SensorCalibration& s : rig.sensors) extractors_.emplace_back(s);
  clouds_.resize(rig.size());
}

void RigCalibrator::Add(const FrameSet& set, const Parallel& pool) {
  preprocess::PointExtractionConfig pc;
  pc.stride = std::max(1, config_.stride);
  pc.normals = true;
  pc.drop_without_normal = true;
  pc.colors = false;
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= rig_.size() || f.depth.raw.empty()) continue;
    const SensorCalibration& s = rig_.sensors[f.sensor_id];
    pc.min_depth_m = s.min_depth_m;
    pc.max_depth_m = s.max_depth_m;
    const RGBDFrame* frame = &f;
    if (config_.remove_flying_pixels) {
      // Mixed pixels at depth edges lie along the camera's rays, surfaces that no other camera
      // sees; they pull ICP along the ray (docs/benchmarks.md, "Machine and peer facts": depth
      // discontinuities poison odometry).
      clean_.sensor_id = f.sensor_id;
      clean_.depth.raw = f.depth.raw;
      clean_.depth.units_per_m = f.depth.units_per_m;
      clean_.mask = f.mask;
      preprocess::RemoveFlyingPixels(clean_.depth, {}, flying_scratch_, pool);
      frame = &clean_;
    }
    extractors_[f.sensor_id].Extract(*frame, Transform3f::Identity(), pc, pool, scratch_);
    PointCloud& c = clouds_[f.sensor_id];
    const bool drop_people = config_.background_only && !scratch_.labels.empty();
    for (std::size_t k = 0; k < scratch_.size(); ++k) {
      if (drop_people && scratch_.labels[k] != 0) continue;
      c.positions.push_back(scratch_.positions[k]);
      c.normals.push_back(scratch_.normals[k]);
    }
  }
}

RigCalibrator::Solution RigCalibrator::Solve(const Parallel& pool) const {
  Solution out;
  std::vector<PointCloud> down(clouds_.size());
  std::vector<Transform3d> poses;
  for (std::size_t i = 0; i < clouds_.size(); ++i) {
    VoxelDownsample(clouds_[i], config_.voxel_m, down[i]);
    out.points.push_back(down[i].size());
    poses.push_back(rig_.sensors[i].T_rig_depth);
  }
  out.result = AlignMultiView(down, poses, multi_view_, pool);
  out.rig = rig_;
  for (std::size_t i = 0; i < out.rig.size(); ++i)
    out.rig.sensors[i].T_rig_depth = out.result.T_world_cam[i];
  return out;
}

}  // namespace telemesh::registration
