#include "telemesh/sim/studio_writer.hpp"

#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/rig_json.hpp"

namespace telemesh::sim {
namespace fs = std::filesystem;

namespace {
std::string ColorModeName(ColorMode m) {
  return m == ColorMode::kNative ? "native" : m == ColorMode::kRegistered ? "registered" : "none";
}
}  // namespace

Expected<StudioWriter> StudioWriter::Create(const fs::path& dir, const Studio& studio,
                                            const StudioWriteOptions& options) {
  StudioWriter w;
  w.dir_ = dir;
  w.options_ = options;
  io::RigFolderWriteOptions ro;
  ro.color_extension = options.color_extension;
  ro.jpeg_quality = options.jpeg_quality;
  TELEMESH_ASSIGN_OR_RETURN(io::RigFolderWriter rw,
                            io::RigFolderWriter::Create(dir, studio.rig(), ro));
  w.rig_writer_.emplace(std::move(rw));
  TELEMESH_RETURN_IF_ERROR(io::WriteRigJson(dir / "gt" / "rig.json", studio.true_rig()));
  const StudioConfig& c = studio.config();
  nlohmann::json doc = {{"scene", "studio"},
                        {"rig", c.rig},
                        {"profile", c.profile},
                        {"motion", std::string(MotionName(c.motion))},
                        {"people", c.people},
                        {"ball_radius_m", c.ball_radius_m},
                        {"height_m", c.height_m},
                        {"seed", c.seed},
                        {"noise", c.noise},
                        {"distortion", c.distortion},
                        {"color", ColorModeName(c.color)},
                        {"fps", c.fps},
                        {"jitter_ms", c.jitter_ms},
                        {"offset_ms", c.offset_ms},
                        {"perturb_rot_deg", c.perturb_rot_deg},
                        {"perturb_trans_m", c.perturb_trans_m},
                        {"gt_depth_units_per_m", kGtDepthUnitsPerM},
                        {"world", "metres, z up, floor at z = 0, subject at the origin facing -y"}};
  TELEMESH_RETURN_IF_ERROR(io::WriteFileAtomic(dir / "gt" / "studio.json", doc.dump(2) + "\n"));
  const fs::path poses = dir / "gt" / "poses.csv";
  w.poses_ = std::fopen(poses.c_str(), "wb");
  if (!w.poses_) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot create", poses.string()));
  std::fprintf(w.poses_, "frame,sensor,t_capture_ns,tx,ty,tz,qx,qy,qz,qw\n");
  return w;
}

StudioWriter::StudioWriter(StudioWriter&& o) noexcept
    : dir_(std::move(o.dir_)),
      rig_writer_(std::move(o.rig_writer_)),
      options_(std::move(o.options_)),
      poses_(o.poses_) {
  o.poses_ = nullptr;
}

StudioWriter& StudioWriter::operator=(StudioWriter&& o) noexcept {
  if (this != &o) {
    (void)Close();
    dir_ = std::move(o.dir_);
    rig_writer_ = std::move(o.rig_writer_);
    options_ = std::move(o.options_);
    poses_ = o.poses_;
    o.poses_ = nullptr;
  }
  return *this;
}

StudioWriter::~StudioWriter() { (void)Close(); }

Status StudioWriter::Write(const FrameSet& set, const StudioTruth& truth, const Studio& studio) {
  if (!rig_writer_ || !poses_)
    return MakeError(ErrorCode::kInvalidArgument, "studio writer is closed");
  TELEMESH_RETURN_IF_ERROR(rig_writer_->Write(set));
  const Rig& rig = studio.true_rig();
  for (const RGBDFrame& f : set.frames) {
    const Transform3d& T = truth.T_world_depth[f.sensor_id];
    const Eigen::Quaterniond q = T.Quaternion().normalized();
    std::fprintf(poses_, "%lld,%u,%lld,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f\n",
                 static_cast<long long>(set.index), f.sensor_id,
                 static_cast<long long>(f.t_capture_ns), T.t.x(), T.t.y(), T.t.z(), q.x(), q.y(),
                 q.z(), q.w());
    if (!options_.gt_images) continue;
    const DepthView& v = truth.views[f.sensor_id];
    const std::string& name = rig.sensors[f.sensor_id].name;
    gt_depth_.Resize(v.depth.width(), v.depth.height());
    for (std::size_t i = 0; i < v.depth.size(); ++i) {
      const float units = v.depth.data()[i] * kGtDepthUnitsPerM;
      gt_depth_.data()[i] =
          static_cast<std::uint16_t>(std::min(65535.0f, std::floor(units + 0.5f)));
    }
    TELEMESH_RETURN_IF_ERROR(io::WriteDepthPng(
        dir_ / "gt" / name / "depth" / fmt::format("{:06d}.png", set.index), gt_depth_.view(), 1));
    TELEMESH_RETURN_IF_ERROR(
        io::WriteMaskPng(dir_ / "gt" / name / "body_index" / fmt::format("{:06d}.png", set.index),
                         v.labels.view(), 1));
  }
  if (std::fflush(poses_) != 0) return MakeError(ErrorCode::kIo, "gt/poses.csv: cannot append");
  if (options_.gt_mesh_every > 0 && set.index % options_.gt_mesh_every == 0) {
    const StudioScene& scene = studio.scene();
    for (std::size_t p = 0; p < scene.people.size(); ++p) {
      TELEMESH_RETURN_IF_ERROR(
          io::WritePly(dir_ / "gt" / "mesh" / fmt::format("{:06d}_person{}.ply", set.index, p),
                       scene.people[p].posed));
    }
  }
  return {};
}

Status StudioWriter::Close() {
  Status s;
  if (rig_writer_) {
    s = rig_writer_->Close();
    rig_writer_.reset();
  }
  if (poses_) {
    if (std::fclose(poses_) != 0 && s) s = MakeError(ErrorCode::kIo, "gt/poses.csv: cannot close");
    poses_ = nullptr;
  }
  return s;
}

}  // namespace telemesh::sim
