#include "telemesh/sim/room_scan.hpp"

#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/sim/random.hpp"
#include "telemesh/sim/rig_preset.hpp"

namespace telemesh::sim {
namespace fs = std::filesystem;

namespace {
constexpr double kScanTwoPi = 2.0 * std::numbers::pi;
constexpr float kTumUnitsPerM = 5000.0f;
constexpr double kTremorHz[3] = {1.3, 2.9, 5.3};
}  // namespace

Expected<std::unique_ptr<RoomScan>> RoomScan::Create(const RoomScanConfig& config,
                                                     const Parallel& /*pool*/) {
  if (!(config.fps > 0 && config.fps <= 1000)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fps {} is outside (0, 1000]", config.fps));
  }
  std::unique_ptr<RoomScan> s(new RoomScan());
  s->config_ = config;
  TELEMESH_ASSIGN_OR_RETURN(s->profile_, GetSensorProfile(config.profile));
  if (!config.distortion) s->profile_.depth_camera.distortion = Distortion{};
  s->profile_.depth_units_per_m = kTumUnitsPerM;
  AddStudioRoom(s->scene_);
  s->scene_.static_triangles = 0;  // the camera moves: nothing to reuse between frames
  for (int i = 0; i < 12; ++i) {
    s->phases_[i] =
        kScanTwoPi *
        Uniform01(Mix64(StreamKey(config.seed, -1, 0, 100 + static_cast<std::uint32_t>(i))));
  }
  return s;
}

Transform3d RoomScan::PoseAt(double t) const {
  const double phi = kScanTwoPi * t / 40.0;
  const Eigen::Vector3d eye(1.6 * std::cos(phi), 1.3 * std::sin(phi),
                            1.45 + 0.1 * std::sin(kScanTwoPi * t / 7.0));
  const Eigen::Vector3d target(1.2 * std::cos(phi + 2.4), 1.2 * std::sin(phi + 2.4),
                               0.9 + 0.2 * std::sin(kScanTwoPi * t / 11.0));
  Transform3d T = LookAt(eye, target);
  // Tremor: three sinusoids per axis (translation and rotation), RMS tremor_m / tremor_deg per
  // axis.
  Eigen::Vector3d dt = Eigen::Vector3d::Zero(), dr = Eigen::Vector3d::Zero();
  for (int a = 0; a < 3; ++a) {
    for (int k = 0; k < 3; ++k) {
      dt[a] += std::sin(kScanTwoPi * kTremorHz[k] * t + phases_[a * 3 + k]);
      dr[a] += std::sin(kScanTwoPi * kTremorHz[k] * t + phases_[(a * 3 + k + 5) % 12]);
    }
  }
  // Each sum of three unit sinusoids has RMS sqrt(3/2).
  const double scale = 1.0 / std::sqrt(1.5);
  dt *= config_.tremor_m * scale;
  dr *= config_.tremor_deg * std::numbers::pi / 180.0 * scale;
  const double angle = dr.norm();
  const Transform3d tremor = angle > 0 ? Transform3d::FromAxisAngle(dr / angle, angle, dt)
                                       : Transform3d::FromRt(Eigen::Matrix3d::Identity(), dt);
  return T * tremor;
}

Status RoomScan::Render(std::int64_t index, const Parallel& pool, RGBDFrame& out,
                        Transform3d& T_world_cam) {
  if (index < 0)
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("frame index {} < 0", index));
  const double t = static_cast<double>(index) / config_.fps;
  T_world_cam = PoseAt(t);
  renderer_.RenderDepth(scene_, profile_.depth_camera, T_world_cam, pool, clean_);
  ApplyDepthNoise(profile_, clean_, config_.noise, StreamKey(config_.seed, index, 0, 1), pool,
                  scratch_, out.depth);
  renderer_.ShadeColor(scene_, lighting_,
                       config_.noise ? static_cast<float>(profile_.color_noise_dn) : 0.0f,
                       StreamKey(config_.seed, index, 0, 2), pool, out.color);
  out.sensor_id = 0;
  out.t_capture_ns = static_cast<std::int64_t>(std::llround(t * 1e9));
  out.mask = MaskImage();
  return {};
}

Expected<TumWriter> TumWriter::Create(const fs::path& dir, const RoomScan& scan) {
  TumWriter w;
  w.dir_ = dir;
  std::error_code ec;
  fs::create_directories(dir / "rgb", ec);
  fs::create_directories(dir / "depth", ec);
  if (ec)
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot create folders: {}", dir.string(), ec.message()));
  Rig rig;
  SensorCalibration cal;
  cal.name = "cam0";
  cal.depth_camera = scan.profile().depth_camera;
  cal.color_camera = scan.profile().depth_camera;  // colour registered to depth, as in TUM
  cal.depth_units_per_m = kTumUnitsPerM;
  cal.min_depth_m = scan.profile().min_depth_m;
  cal.max_depth_m = scan.profile().max_depth_m;
  rig.sensors.push_back(cal);
  TELEMESH_RETURN_IF_ERROR(io::WriteRigJson(dir / "rig.json", rig));
  TriangleMesh mesh;
  SceneToMesh(scan.scene(), mesh);
  TELEMESH_RETURN_IF_ERROR(io::WritePly(dir / "mesh.ply", mesh));
  const auto open = [&](const char* name, const char* header, std::FILE*& f) -> Status {
    f = std::fopen((dir / name).c_str(), "wb");
    if (!f)
      return MakeError(ErrorCode::kIo, fmt::format("{}: cannot create", (dir / name).string()));
    std::fprintf(f, "%s", header);
    return {};
  };
  TELEMESH_RETURN_IF_ERROR(
      open("rgb.txt", "# color images\n# telemesh simulate room\n# timestamp filename\n", w.rgb_));
  TELEMESH_RETURN_IF_ERROR(open(
      "depth.txt", "# depth maps\n# telemesh simulate room\n# timestamp filename\n", w.depth_));
  TELEMESH_RETURN_IF_ERROR(open("associations.txt", "", w.assoc_));
  TELEMESH_RETURN_IF_ERROR(open(
      "groundtruth.txt",
      "# ground truth trajectory\n# telemesh simulate room\n# timestamp tx ty tz qx qy qz qw\n",
      w.gt_));
  return w;
}

TumWriter::TumWriter(TumWriter&& o) noexcept
    : dir_(std::move(o.dir_)), rgb_(o.rgb_), depth_(o.depth_), assoc_(o.assoc_), gt_(o.gt_) {
  o.rgb_ = o.depth_ = o.assoc_ = o.gt_ = nullptr;
}

TumWriter& TumWriter::operator=(TumWriter&& o) noexcept {
  if (this != &o) {
    (void)Close();
    dir_ = std::move(o.dir_);
    rgb_ = o.rgb_;
    depth_ = o.depth_;
    assoc_ = o.assoc_;
    gt_ = o.gt_;
    o.rgb_ = o.depth_ = o.assoc_ = o.gt_ = nullptr;
  }
  return *this;
}

TumWriter::~TumWriter() { (void)Close(); }

Status TumWriter::Write(double t_s, const RGBDFrame& frame, const Transform3d& T) {
  if (!rgb_) return MakeError(ErrorCode::kInvalidArgument, "TUM writer is closed");
  const std::string stamp = fmt::format("{:.6f}", t_s);
  TELEMESH_RETURN_IF_ERROR(
      io::WriteDepthPng(dir_ / "depth" / (stamp + ".png"), frame.depth.raw.view(), 1));
  TELEMESH_RETURN_IF_ERROR(
      io::WriteColorImage(dir_ / "rgb" / (stamp + ".png"), frame.color.view()));
  std::fprintf(rgb_, "%s rgb/%s.png\n", stamp.c_str(), stamp.c_str());
  std::fprintf(depth_, "%s depth/%s.png\n", stamp.c_str(), stamp.c_str());
  std::fprintf(assoc_, "%s rgb/%s.png %s depth/%s.png\n", stamp.c_str(), stamp.c_str(),
               stamp.c_str(), stamp.c_str());
  const Eigen::Quaterniond q = T.Quaternion().normalized();
  std::fprintf(gt_, "%s %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", stamp.c_str(), T.t.x(), T.t.y(),
               T.t.z(), q.x(), q.y(), q.z(), q.w());
  if (std::fflush(gt_) != 0) return MakeError(ErrorCode::kIo, "groundtruth.txt: cannot append");
  return {};
}

Status TumWriter::Close() {
  bool ok = true;
  for (std::FILE** f : {&rgb_, &depth_, &assoc_, &gt_}) {
    if (*f) {
      ok = std::fclose(*f) == 0 && ok;
      *f = nullptr;
    }
  }
  if (!ok)
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot close the TUM index files", dir_.string()));
  return {};
}

}  // namespace telemesh::sim
