#include "telemesh/sim/fleet.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kLane = -1.75;        // right lane centre, metres left of the road centre
constexpr double kSpeedSwing = 0.15;   // +-15 % speed variation...
constexpr double kSpeedPeriod = 37.0;  // ...with this period, seconds

nlohmann::json PoseJson(const Transform3d& T) {
  const Eigen::Quaterniond q(T.R);
  return {{"translation", {T.t.x(), T.t.y(), T.t.z()}},
          {"rotation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

// Camera frames (x right, y down, z forward) in base_link (x forward, y left, z up), turned by
// `yaw` about z.
Matrix3d CameraRotation(double yaw) {
  Matrix3d R_front;
  R_front << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  return Eigen::AngleAxisd(yaw, Vector3d::UnitZ()).toRotationMatrix() * R_front;
}

Unexpected Io(const std::filesystem::path& path, const char* what) {
  return MakeError(ErrorCode::kIo, fmt::format("{}: cannot {}", path.string(), what));
}

}  // namespace

const char* Fleet::CameraName(int cam) {
  static const char* kNames[kFleetCameras] = {"front", "left", "right"};
  return cam >= 0 && cam < kFleetCameras ? kNames[cam] : "?";
}

Rgb8 TerrainClassColor(std::uint8_t label) {
  switch (label) {
    case 1:
      return {150, 120, 90};  // ground
    case 2:
      return {220, 60, 50};  // building
    case 3:
      return {60, 200, 70};  // vegetation
    case 4:
      return {60, 120, 240};  // vehicle
    default:
      return {200, 200, 200};
  }
}

Expected<std::unique_ptr<Fleet>> Fleet::Create(const FleetConfig& config, const Parallel& pool) {
  if (config.robots < 1 || config.robots > 16) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fleet robots: {} is not 1-16", config.robots));
  }
  if (!(config.seconds > 0.0 && config.seconds <= 86400.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fleet seconds: {} is not in (0, 86400]", config.seconds));
  }
  if (!(config.camera_hz >= 0.0 && config.camera_hz <= 30.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fleet camera_hz: {} is not 0-30", config.camera_hz));
  }
  if (!(config.camera_noise_dn >= 0.0 && config.camera_noise_dn <= 20.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fleet camera_noise_dn: {} is not 0-20", config.camera_noise_dn));
  }
  if (!(config.speed_mps > 0.0 && config.speed_mps <= 30.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fleet speed_mps: {} is not in (0, 30]", config.speed_mps));
  }
  if (!(config.nav.imu.rate_hz >= 1.0 && config.nav.imu.rate_hz <= 2000.0 &&
        config.nav.gps.rate_hz >= 0.1 && config.nav.gps.rate_hz <= 100.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("fleet rates: IMU {} Hz (1-2000), GPS {} Hz (0.1-100)",
                                 config.nav.imu.rate_hz, config.nav.gps.rate_hz));
  }
  auto f = std::unique_ptr<Fleet>(new Fleet());
  f->config_ = config;
  f->config_.terrain.seed = config.seed;
  TELEMESH_ASSIGN_OR_RETURN(f->lidar_, LidarModelByName(config.lidar));
  TELEMESH_ASSIGN_OR_RETURN(f->terrain_, BuildTerrain(f->config_.terrain, pool));
  f->bvh_.Build(f->terrain_.geometry.positions, f->terrain_.geometry.triangles);
  f->camera_.intrinsics =
      PinholeIntrinsics::FromFov(640, 480, 90.0, 2.0 * std::atan(0.75) * 180.0 / std::numbers::pi);
  f->T_base_lidar_ = Transform3d::FromRt(Matrix3d::Identity(), Vector3d(0.0, 0.0, 1.9));
  const double yaws[kFleetCameras] = {0.0, std::numbers::pi / 2, -std::numbers::pi / 2};
  for (int c = 0; c < kFleetCameras; ++c) {
    const Matrix3d R = CameraRotation(yaws[c]);
    f->T_base_cam_[static_cast<std::size_t>(c)] =
        Transform3d::FromRt(R, Vector3d(0.25 * std::cos(yaws[c]), 0.25 * std::sin(yaws[c]), 1.6));
  }
  for (int k = 0; k < config.robots; ++k) {
    const std::uint64_t h =
        Mix64(StreamKey(config.seed, -11, static_cast<std::uint32_t>(k), 0xF1EEu));
    f->s0_.push_back(f->terrain_.road_length_m * (k + 0.05 * (Uniform01(h) - 0.5)) / config.robots);
    f->phase_.push_back(kTwoPi * Uniform01(Mix64(h)));
  }
  return f;
}

Vector3d Fleet::PathPoint(int robot, double t) const {
  const auto r = static_cast<std::size_t>(robot);
  const double w = kTwoPi / kSpeedPeriod;
  // ds/dt = v (1 + swing cos(w t + phase)) along the centre line: the speed varies smoothly around
  // its mean.
  const double s =
      s0_[r] + config_.speed_mps *
                   (t + kSpeedSwing / w * (std::sin(w * t + phase_[r]) - std::sin(phase_[r])));
  const double u = terrain_.RoadParameter(s);
  const Vector3d c = terrain_.RoadCentre(u);
  const Vector3d d = terrain_.RoadCentre(u + 1e-5) - terrain_.RoadCentre(u - 1e-5);
  const Eigen::Vector2d left = Eigen::Vector2d(-d.y(), d.x()).normalized();
  const double lateral =
      kLane + 0.2 * std::sin(0.4 * t + phase_[r]);  // gentle weaving within the lane
  return {c.x() + lateral * left.x(), c.y() + lateral * left.y(), c.z()};
}

Transform3d Fleet::PoseAt(int robot, double t) const {
  constexpr double h = 1e-3;
  const Vector3d p = PathPoint(robot, t);
  const Vector3d fwd = (PathPoint(robot, t + h) - PathPoint(robot, t - h)).normalized();
  const Vector3d left = Vector3d::UnitZ().cross(fwd).normalized();
  Matrix3d R;
  R.col(0) = fwd;
  R.col(1) = left;
  R.col(2) = fwd.cross(left);
  return Transform3d::FromRt(R, p);
}

void Fleet::ImuTruth(int robot, double t, Vector3d& accel, Vector3d& gyro) const {
  constexpr double h = 1e-2;
  const Vector3d a_world =
      (PathPoint(robot, t + h) - 2.0 * PathPoint(robot, t) + PathPoint(robot, t - h)) / (h * h);
  const Transform3d T = PoseAt(robot, t);
  accel = T.R.transpose() * (a_world - GravityEnu());
  const Eigen::AngleAxisd step(PoseAt(robot, t - h).R.transpose() * PoseAt(robot, t + h).R);
  gyro = step.axis() * (step.angle() / (2.0 * h));
}

void Fleet::Scan(int robot, std::int64_t index, const Parallel& pool, io::LidarScan& out,
                 LidarTruth* truth) {
  const auto steps = static_cast<std::size_t>(lidar_.azimuth_steps);
  sweep_poses_.resize(steps);
  const double t0 = static_cast<double>(index) / lidar_.rate_hz;
  pool.For(0, static_cast<std::int64_t>(steps), 64, [&](std::int64_t s0, std::int64_t s1) {
    for (auto s = s0; s < s1; ++s) {
      sweep_poses_[static_cast<std::size_t>(s)] =
          PoseAt(robot, t0 + static_cast<double>(s) * lidar_.cycle_s) * T_base_lidar_;
    }
  });
  const std::uint64_t key =
      StreamKey(config_.seed, index, static_cast<std::uint32_t>(robot), 0x11DA5u);
  CastRevolution(lidar_, terrain_.geometry, bvh_, sweep_poses_, config_.lidar_noise, key, pool, out,
                 truth);
}

void Fleet::RenderCamera(int robot, int cam, double t, const Parallel& pool, ColorImage& out) {
  const Transform3d T_world_cam = PoseAt(robot, t) * T_base_cam(cam);
  ViewRenderer& r = renderers_[static_cast<std::size_t>(cam)];
  r.RenderColor(terrain_.geometry, camera_, T_world_cam, lighting_, 0.0f, 0, pool, out);
  // Sky where nothing is hit (the renderer's black background: every outdoor albedo is shaded to at
  // least 5 grey levels, so black means no surface): a gradient from a hazy horizon to blue by the
  // ray's elevation.
  const PinholeIntrinsics& k = camera_.intrinsics;
  const Eigen::Vector3f row2 = T_world_cam.R.row(2).cast<float>();
  const auto fx = static_cast<float>(k.fx), fy = static_cast<float>(k.fy);
  const auto cx = static_cast<float>(k.cx), cy = static_cast<float>(k.cy);
  pool.For(0, k.height, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      Rgb8* row = out.data() + static_cast<std::ptrdiff_t>(y) * k.width;
      for (int x = 0; x < k.width; ++x) {
        if (row[x].r != 0 || row[x].g != 0 || row[x].b != 0) continue;
        const Eigen::Vector3f ray((static_cast<float>(x) - cx) / fx,
                                  (static_cast<float>(y) - cy) / fy, 1.0f);
        const float up = std::clamp(2.0f * row2.dot(ray) / ray.norm(), 0.0f, 1.0f);
        row[x] = {static_cast<std::uint8_t>(205.0f - 95.0f * up),
                  static_cast<std::uint8_t>(215.0f - 65.0f * up),
                  static_cast<std::uint8_t>(230.0f - 20.0f * up)};
      }
    }
  });
  if (!config_.camera_noise || config_.camera_noise_dn <= 0.0) return;
  // The sensor noise after the sky (the sky is seen through the same sensor), as the RGB-D
  // profiles' colour: one triangular luminance draw per pixel from a hash of the pixel index and a
  // key of (seed, robot, camera, time in microseconds), added to each channel.
  const std::uint64_t key =
      StreamKey(config_.seed, std::llround(t * 1e6),
                static_cast<std::uint32_t>(robot * kFleetCameras + cam), 0xC0105u);
  const std::uint32_t key32 = Hash32(static_cast<std::uint32_t>(key ^ (key >> 32)));
  const auto dn = static_cast<float>(config_.camera_noise_dn);
  std::uint8_t* const px = reinterpret_cast<std::uint8_t*>(out.data());
  static_assert(sizeof(Rgb8) == 3);
  pool.For(0, k.height, 16, [&](std::int64_t y0, std::int64_t y1) {
    const auto i0 = static_cast<std::uint32_t>(y0 * k.width),
               i1 = static_cast<std::uint32_t>(y1 * k.width);
    for (std::uint32_t i = i0; i < i1; ++i) {
      const float n = dn * Triangular(Hash32(i ^ key32)) + 0.5f;
      for (int ch = 0; ch < 3; ++ch) {
        std::uint8_t& v = px[3 * static_cast<std::size_t>(i) + static_cast<std::size_t>(ch)];
        v = static_cast<std::uint8_t>(std::clamp(FastFloor(static_cast<float>(v) + n), 0, 255));
      }
    }
  });
}

struct FleetWriter::RobotLog {
  std::filesystem::path dir;
  std::FILE* frames = nullptr;
  std::FILE* imu = nullptr;
  std::FILE* gps = nullptr;
  NavErrors nav;
  std::vector<io::TimedPose> truth;
  std::int64_t imu_n = 0, gps_n = 0, cam_n = 0;
  RobotLog(const NavNoise& noise, std::uint64_t key) : nav(noise, key) {}
  ~RobotLog() {
    for (std::FILE* f : {frames, imu, gps})
      if (f != nullptr) std::fclose(f);
  }
};

FleetWriter::FleetWriter(FleetWriter&&) noexcept = default;
FleetWriter& FleetWriter::operator=(FleetWriter&&) noexcept = default;
FleetWriter::~FleetWriter() = default;

Expected<FleetWriter> FleetWriter::Create(const std::filesystem::path& dir, Fleet& fleet) {
  FleetWriter w;
  w.fleet_ = &fleet;
  w.dir_ = dir;
  const FleetConfig& c = fleet.config();
  const LidarModel& L = fleet.lidar();
  w.steps_ = static_cast<std::int64_t>(std::ceil(c.seconds * L.rate_hz - 1e-9));
  std::error_code ec;
  std::filesystem::create_directories(dir / "gt", ec);
  if (ec) return Io(dir / "gt", "create the folder");
  // fleet.json: everything a reader needs to interpret the logs.
  nlohmann::json cams = nlohmann::json::array();
  const PinholeIntrinsics& k = fleet.camera().intrinsics;
  for (int i = 0; i < kFleetCameras; ++i) {
    cams.push_back({{"name", Fleet::CameraName(i)},
                    {"folder", fmt::format("cam{}", i)},
                    {"width", k.width},
                    {"height", k.height},
                    {"fx", k.fx},
                    {"fy", k.fy},
                    {"cx", k.cx},
                    {"cy", k.cy},
                    {"rate_hz", c.camera_hz},
                    {"noise_dn", c.camera_noise ? c.camera_noise_dn : 0.0},
                    {"T_base_cam", PoseJson(fleet.T_base_cam(i))}});
  }
  const NavNoise& n = c.nav;
  nlohmann::json robots = nlohmann::json::array();
  for (int r = 0; r < c.robots; ++r)
    robots.push_back({{"id", r}, {"folder", fmt::format("robot_{}", r)}});
  nlohmann::json doc = {
      {"format", "telemesh-fleet"},
      {"version", 1},
      {"seed", c.seed},
      {"seconds", c.seconds},
      {"world_frame", "ENU (x east, y north, z up), metres"},
      {"origin",
       {{"lat_deg", c.origin_lat_lon_alt.x()},
        {"lon_deg", c.origin_lat_lon_alt.y()},
        {"alt_m", c.origin_lat_lon_alt.z()}}},
      {"scene",
       {{"name", "terrain"},
        {"size_m", fleet.terrain().config.size_m},
        {"cell_m", fleet.terrain().config.cell_m},
        {"road_length_m", fleet.terrain().road_length_m},
        {"mesh", "gt/terrain.ply"},
        {"labels",
         {{"0", "unlabelled"},
          {"1", "ground"},
          {"2", "building"},
          {"3", "vegetation"},
          {"4", "vehicle"}}}}},
      {"base_link", "x forward, y left, z up, on the road surface"},
      {"lidar",
       {{"model", L.name},
        {"folder", "lidar"},
        {"rate_hz", L.rate_hz},
        {"azimuth_steps", L.azimuth_steps},
        {"elevation_deg", L.elevation_deg},
        {"min_range_m", L.min_range_m},
        {"max_range_m", L.max_range_m},
        {"range_sigma_m", c.lidar_noise.range ? L.range_sigma_m : 0.0f},
        {"dropout", c.lidar_noise.dropouts ? L.dropout : 0.0f},
        {"fields", {"x", "y", "z", "intensity", "ring", "azimuth", "t", "label"}},
        {"T_base_lidar", PoseJson(fleet.T_base_lidar())}}},
      {"cameras", cams},
      {"imu",
       {{"rate_hz", n.imu.rate_hz},
        {"accel_noise_density", n.imu.accel_noise_density},
        {"accel_bias_walk", n.imu.accel_bias_walk},
        {"accel_bias_initial", n.imu.accel_bias_initial},
        {"gyro_noise_density", n.imu.gyro_noise_density},
        {"gyro_bias_walk", n.imu.gyro_bias_walk},
        {"gyro_bias_initial", n.imu.gyro_bias_initial},
        {"T_base_imu", PoseJson(Transform3d::Identity())}}},
      {"gps",
       {{"rate_hz", n.gps.rate_hz},
        {"horizontal_sigma_m", n.gps.horizontal_sigma_m},
        {"vertical_sigma_m", n.gps.vertical_sigma_m},
        {"bias_horizontal_m", n.gps.bias_horizontal_m},
        {"bias_vertical_m", n.gps.bias_vertical_m},
        {"bias_tau_s", n.gps.bias_tau_s},
        {"antenna_in_base", {0.0, 0.0, 0.0}}}},
      {"ins",
       {{"roll_pitch_sigma_deg", n.ins.roll_pitch_sigma_deg},
        {"yaw_sigma_deg", n.ins.yaw_sigma_deg},
        {"tau_s", n.ins.tau_s}}},
      {"robots", robots},
  };
  TELEMESH_RETURN_IF_ERROR(io::WriteFileAtomic(dir / "fleet.json", doc.dump(2) + "\n"));
  TELEMESH_RETURN_IF_ERROR(WriteLabelledPly(dir / "gt" / "terrain.ply", fleet.terrain().geometry));
  for (int r = 0; r < c.robots; ++r) {
    auto log = std::make_unique<RobotLog>(
        c.nav, StreamKey(c.seed, -13, static_cast<std::uint32_t>(r), 0x1A1Au));
    log->dir = dir / fmt::format("robot_{}", r);
    for (const char* sub : {"lidar", "cam0", "cam1", "cam2"}) {
      if (c.camera_hz <= 0.0 && sub[0] == 'c') continue;
      std::filesystem::create_directories(log->dir / sub, ec);
      if (ec) return Io(log->dir / sub, "create the folder");
    }
    log->frames = std::fopen((log->dir / "frames.csv").c_str(), "wb");
    log->imu = std::fopen((log->dir / "imu.csv").c_str(), "wb");
    log->gps = std::fopen((log->dir / "gps.csv").c_str(), "wb");
    if (log->frames == nullptr || log->imu == nullptr || log->gps == nullptr)
      return Io(log->dir, "open the CSV files");
    std::fputs("t_s,sensor,file\n", log->frames);
    std::fputs("t_s,ax,ay,az,gx,gy,gz,qx,qy,qz,qw\n", log->imu);
    std::fputs("t_s,lat_deg,lon_deg,alt_m,east_m,north_m,up_m\n", log->gps);
    w.robots_.push_back(std::move(log));
  }
  return w;
}

Status FleetWriter::WriteStep(std::int64_t step, const Parallel& pool) {
  Fleet& f = *fleet_;
  const FleetConfig& c = f.config();
  const double t1 = static_cast<double>(step + 1) / f.lidar().rate_hz;
  const auto before = [&](std::int64_t n, double rate) {
    return static_cast<double>(n) / rate < t1 - 1e-9;
  };
  for (int r = 0; r < c.robots; ++r) {
    RobotLog& log = *robots_[static_cast<std::size_t>(r)];
    const double t0 = static_cast<double>(step) / f.lidar().rate_hz;
    f.Scan(r, step, pool, scan_);
    const std::string lidar_file = fmt::format("lidar/{:06d}.pcd", step);
    TELEMESH_RETURN_IF_ERROR(io::WriteLidarPcd(log.dir / lidar_file, scan_));
    fmt::print(log.frames, "{:.9f},lidar,{}\n", t0, lidar_file);
    for (; c.camera_hz > 0.0 && before(log.cam_n, c.camera_hz); ++log.cam_n) {
      const double t = static_cast<double>(log.cam_n) / c.camera_hz;
      for (int cam = 0; cam < kFleetCameras; ++cam) {
        f.RenderCamera(r, cam, t, pool, image_);
        const std::string file = fmt::format("cam{}/{:06d}.jpg", cam, log.cam_n);
        TELEMESH_RETURN_IF_ERROR(io::WriteColorImage(log.dir / file, image_.view()));
        fmt::print(log.frames, "{:.9f},cam{},{}\n", t, cam, file);
      }
    }
    ImuSample s;
    for (; before(log.imu_n, c.nav.imu.rate_hz); ++log.imu_n) {
      const double t = static_cast<double>(log.imu_n) / c.nav.imu.rate_hz;
      Vector3d accel, gyro;
      f.ImuTruth(r, t, accel, gyro);
      const Transform3d T = f.PoseAt(r, t);
      log.nav.NextImu(accel, gyro, Eigen::Quaterniond(T.R), s);
      fmt::print(log.imu,
                 "{:.9f},{:.6f},{:.6f},{:.6f},{:.7f},{:.7f},{:.7f},{:.9f},{:.9f},{:.9f},{:.9f}\n",
                 t, s.accel.x(), s.accel.y(), s.accel.z(), s.gyro.x(), s.gyro.y(), s.gyro.z(),
                 s.q_world_base.x(), s.q_world_base.y(), s.q_world_base.z(), s.q_world_base.w());
      log.truth.push_back({static_cast<std::int64_t>(std::llround(t * 1e9)), T});
    }
    for (; before(log.gps_n, c.nav.gps.rate_hz); ++log.gps_n) {
      const double t = static_cast<double>(log.gps_n) / c.nav.gps.rate_hz;
      const Vector3d enu = log.nav.NextGps(f.PoseAt(r, t).t);
      const Vector3d geo = EnuToGeodetic(enu, c.origin_lat_lon_alt);
      fmt::print(log.gps, "{:.9f},{:.9f},{:.9f},{:.4f},{:.4f},{:.4f},{:.4f}\n", t, geo.x(), geo.y(),
                 geo.z(), enu.x(), enu.y(), enu.z());
    }
  }
  return {};
}

Status FleetWriter::Close() {
  for (auto& log : robots_) {
    TELEMESH_RETURN_IF_ERROR(io::WriteTumTrajectory(log->dir / "groundtruth.txt", log->truth));
    for (std::FILE** fp : {&log->frames, &log->imu, &log->gps}) {
      if (*fp != nullptr && std::fclose(*fp) != 0) {
        *fp = nullptr;
        return Io(log->dir, "write the CSV files");
      }
      *fp = nullptr;
    }
  }
  return {};
}

void FleetPreview(Fleet& fleet, const Parallel& pool, ColorImage& out) {
  constexpr int kW = 960, kH = 720, kTop = 480;
  out.Resize(kW, kH);
  std::fill(out.data(), out.data() + static_cast<std::ptrdiff_t>(kW) * kH, Rgb8{30, 30, 34});
  const auto put = [&](int x, int y, Rgb8 c) {
    if (x >= 0 && y >= 0 && x < kW && y < kH)
      out.data()[static_cast<std::ptrdiff_t>(y) * kW + x] = c;
  };
  // Top view: a pinhole camera 700 m above the centre looking down (near-orthographic), x east to
  // the right.
  const double half = 0.5 * fleet.terrain().config.size_m;
  CameraModel top;
  const double fov = 2.0 * std::atan(half * 1.02 / 700.0) * 180.0 / std::numbers::pi;
  top.intrinsics = PinholeIntrinsics::FromFov(kTop, kTop, fov, fov);
  Matrix3d R;
  R << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  const Transform3d T_world_top = Transform3d::FromRt(R, Vector3d(0, 0, 700.0));
  ViewRenderer renderer;
  ColorImage view;
  renderer.RenderColor(fleet.terrain().geometry, top, T_world_top, Lighting{}, 0.0f, 0, pool, view);
  for (int y = 0; y < kTop; ++y)
    for (int x = 0; x < kTop; ++x)
      put(x, y, view.data()[static_cast<std::ptrdiff_t>(y) * kTop + x]);
  const Transform3d T_top_world = T_world_top.Inverse();
  const auto project = [&](const Vector3d& p_world, int& u, int& v) {
    const Vector3d p = T_top_world * p_world;
    const Eigen::Vector2d px = top.Project(p);
    u = static_cast<int>(std::lround(px.x()));
    v = static_cast<int>(std::lround(px.y()));
  };
  const FleetConfig& c = fleet.config();
  static const Rgb8 kRobot[4] = {{255, 240, 60}, {255, 120, 220}, {80, 230, 255}, {255, 160, 40}};
  for (int r = 0; r < c.robots; ++r) {
    for (double t = 0; t <= c.seconds; t += 0.25) {
      int u = 0, v = 0;
      project(fleet.PoseAt(r, t).t, u, v);
      put(u, v, kRobot[r % 4]);
      put(u + 1, v, kRobot[r % 4]);
    }
  }
  // Robot 0's first sweep: in the top view and a 96 m bird's-eye (5 px/m) on the right.
  io::LidarScan scan;
  fleet.Scan(0, 0, pool, scan);
  const Transform3d T_world_lidar = fleet.PoseAt(0, 0.05) * fleet.T_base_lidar();
  const Transform3d T_base = fleet.PoseAt(0, 0.05);
  for (std::size_t i = 0; i < scan.cloud.size(); ++i) {
    const Vector3d p_world = T_world_lidar * scan.cloud.positions[i].cast<double>();
    const Rgb8 col = TerrainClassColor(scan.cloud.labels[i]);
    int u = 0, v = 0;
    project(p_world, u, v);
    put(u, v, col);
    // Bird's-eye in base_link axes: forward up the panel.
    const Vector3d q = T_base.Inverse() * p_world;
    const int bx = kTop + 240 - static_cast<int>(std::lround(q.y() * 5.0));
    const int by = 240 - static_cast<int>(std::lround(q.x() * 5.0));
    if (bx >= kTop) put(bx, by, col);
  }
  // Robot 0's cameras, half size, along the bottom.
  for (int cam = 0; cam < kFleetCameras; ++cam) {
    fleet.RenderCamera(0, cam, 0.0, pool, view);
    const int ox = cam * 320, w = view.width();
    for (int y = 0; y < 240; ++y) {
      for (int x = 0; x < 320; ++x) {
        int acc[3] = {0, 0, 0};
        for (int dy = 0; dy < 2; ++dy) {
          for (int dx = 0; dx < 2; ++dx) {
            const Rgb8 p = view.data()[static_cast<std::ptrdiff_t>(2 * y + dy) * w + 2 * x + dx];
            acc[0] += p.r;
            acc[1] += p.g;
            acc[2] += p.b;
          }
        }
        put(ox + x, kTop + y,
            {static_cast<std::uint8_t>(acc[0] / 4), static_cast<std::uint8_t>(acc[1] / 4),
             static_cast<std::uint8_t>(acc[2] / 4)});
      }
    }
  }
}

}  // namespace telemesh::sim
