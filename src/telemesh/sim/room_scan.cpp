#include "telemesh/sim/room_scan.hpp"

#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/rig_folder.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/sim/random.hpp"
#include "telemesh/sim/rig_preset.hpp"

namespace telemesh::sim {
namespace fs = std::filesystem;

namespace {
constexpr double kScanTwoPi = 2.0 * std::numbers::pi;
constexpr float kTumUnitsPerM = 5000.0f;

// Time of IMU sample k at `rate` Hz, in ns.
std::int64_t ImuTimeNs(std::int64_t k, double rate) {
  return static_cast<std::int64_t>(std::llround(static_cast<double>(k) * 1e9 / rate));
}
std::int64_t FrameTimeNs(std::int64_t index, double fps) {
  return static_cast<std::int64_t>(std::llround(static_cast<double>(index) / fps * 1e9));
}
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
  if (config.floor) {
    FloorConfig fc = config.floor_config;
    fc.seed = config.seed;
    TELEMESH_ASSIGN_OR_RETURN(s->floor_, BuildFloor(fc));
    s->scene_ = std::move(s->floor_.geometry);
    s->floor_.geometry.Clear();
  } else {
    AddStudioRoom(s->scene_);
  }
  s->scene_.static_triangles = 0;  // the camera moves: nothing to reuse between frames
  if (config.imu && !(config.imu_noise.rate_hz >= 10.0 && config.imu_noise.rate_hz <= 10000.0)) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("IMU rate {} Hz is outside [10, 10000]", config.imu_noise.rate_hz));
  }
  for (int i = 0; i < 12; ++i) {
    s->phases_[i] =
        kScanTwoPi *
        Uniform01(Mix64(StreamKey(config.seed, -1, 0, 100 + static_cast<std::uint32_t>(i))));
  }
  return s;
}

template <typename S>
kin::Pose<S> RoomScan::Trajectory(S t) const {
  using std::cos;
  using std::sin;
  kin::Pose<S> path;
  if (config_.floor) {
    path = WalkPose(floor_, t);
  } else {
    const S phi = S(kScanTwoPi / 40.0) * t;
    const kin::V3<S> eye{S(1.6) * cos(phi), S(1.3) * sin(phi),
                         S(1.45) + S(0.1) * sin(S(kScanTwoPi / 7.0) * t)};
    const kin::V3<S> target{S(1.2) * cos(phi + S(2.4)), S(1.2) * sin(phi + S(2.4)),
                            S(0.9) + S(0.2) * sin(S(kScanTwoPi / 11.0) * t)};
    path = kin::LookAt(eye, target);
  }
  return path * kin::Tremor(t, phases_, config_.tremor_m, config_.tremor_deg);
}

Transform3d RoomScan::PoseAt(double t) const { return kin::ToTransform(Trajectory(t)); }

void RoomScan::ImuTruth(double t, Eigen::Vector3d& accel, Eigen::Vector3d& gyro) const {
  kin::ImuTruth(Trajectory(kin::Jet(t, 1.0, 0.0)), accel, gyro);
}

Status RoomScan::ImuSince(std::int64_t index, std::vector<telemesh::ImuSample>& out) {
  out.clear();
  if (!config_.imu) return {};
  if (index < 0)
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("frame index {} < 0", index));
  const double rate = config_.imu_noise.rate_hz;
  const std::int64_t t1 = FrameTimeNs(index, config_.fps);
  // First sample after the previous frame set (all from 0 for the first set).
  std::int64_t k0 = 0;
  if (index > 0) {
    const std::int64_t t0 = FrameTimeNs(index - 1, config_.fps);
    k0 = std::max<std::int64_t>(
        0, static_cast<std::int64_t>(static_cast<double>(t0) * 1e-9 * rate) - 2);
    while (ImuTimeNs(k0, rate) <= t0) ++k0;
  }
  if (!imu_errors_ || k0 < imu_next_) {
    NavNoise noise;
    noise.imu = config_.imu_noise;
    if (!config_.noise) {
      noise.imu.accel_noise_density = noise.imu.accel_bias_walk = noise.imu.accel_bias_initial = 0;
      noise.imu.gyro_noise_density = noise.imu.gyro_bias_walk = noise.imu.gyro_bias_initial = 0;
    }
    imu_errors_ = std::make_unique<NavErrors>(noise, StreamKey(config_.seed, -2, 0, 300));
    imu_next_ = 0;
  }
  ImuSample sample;  // the navigation model's sample (with an attitude this camera does not use)
  const Eigen::Quaterniond identity = Eigen::Quaterniond::Identity();
  // Skipped samples still advance the error processes (bias random walks).
  for (; imu_next_ < k0; ++imu_next_)
    imu_errors_->NextImu(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), identity, sample);
  for (; ImuTimeNs(imu_next_, rate) <= t1; ++imu_next_) {
    Eigen::Vector3d accel, gyro;
    const double t = static_cast<double>(imu_next_) / rate;
    ImuTruth(t, accel, gyro);
    imu_errors_->NextImu(accel, gyro, identity, sample);
    out.push_back({ImuTimeNs(imu_next_, rate), sample.accel, sample.gyro});
  }
  return {};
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
  out.t_capture_ns = FrameTimeNs(index, config_.fps);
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
  if (scan.config().imu) {
    TELEMESH_RETURN_IF_ERROR(
        open("imu.csv", io::ImuCsvHead(Transform3d::Identity()).c_str(), w.imu_));
  }
  return w;
}

TumWriter::TumWriter(TumWriter&& o) noexcept
    : dir_(std::move(o.dir_)),
      rgb_(o.rgb_),
      depth_(o.depth_),
      assoc_(o.assoc_),
      gt_(o.gt_),
      imu_(o.imu_) {
  o.rgb_ = o.depth_ = o.assoc_ = o.gt_ = o.imu_ = nullptr;
}

TumWriter& TumWriter::operator=(TumWriter&& o) noexcept {
  if (this != &o) {
    (void)Close();
    dir_ = std::move(o.dir_);
    rgb_ = o.rgb_;
    depth_ = o.depth_;
    assoc_ = o.assoc_;
    gt_ = o.gt_;
    imu_ = o.imu_;
    o.rgb_ = o.depth_ = o.assoc_ = o.gt_ = o.imu_ = nullptr;
  }
  return *this;
}

TumWriter::~TumWriter() { (void)Close(); }

Status TumWriter::Write(double t_s, const RGBDFrame& frame, const Transform3d& T,
                        std::span<const telemesh::ImuSample> imu) {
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
  if (imu_ && !imu.empty()) {
    const std::string lines = io::FormatImuCsv(imu);
    if (std::fputs(lines.c_str(), imu_) < 0 || std::fflush(imu_) != 0)
      return MakeError(ErrorCode::kIo, "imu.csv: cannot append");
  }
  return {};
}

Status TumWriter::Close() {
  bool ok = true;
  for (std::FILE** f : {&rgb_, &depth_, &assoc_, &gt_, &imu_}) {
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
