#include "telemesh/fleet/robot_source.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/lidar.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/trajectory.hpp"
#include "telemesh/sim/fleet.hpp"
#include "telemesh/sim/random.hpp"
#include "telemesh/sim/sim_source.hpp"

namespace telemesh::fleet {
namespace {

namespace fs = std::filesystem;
using Eigen::Quaterniond;
using Eigen::Vector3d;

Unexpected Invalid(std::string message) {
  return MakeError(ErrorCode::kInvalidArgument, std::move(message));
}

// ---------------------------------------------------------------------------------------------
// Pacing: frame n is returned no earlier than n / rate after frame 0 (on a steady clock) and never
// sooner than 1 / rate after the frame before it, so a consumer never sees the source faster than
// its sensor; a source that falls behind runs as fast as it can, without bursts to catch up.
class Pacer {
 public:
  void Wait(std::int64_t n, double rate_hz) {
    using SteadyClock = std::chrono::steady_clock;
    const auto seconds = [](double s) {
      return std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(s));
    };
    if (n == 0 || !started_) {
      start_ = last_ = SteadyClock::now();
      started_ = true;
      return;
    }
    const auto due = std::max(start_ + seconds(static_cast<double>(n) / rate_hz),
                              last_ + seconds(1.0 / rate_hz));
    std::this_thread::sleep_until(due);
    last_ = SteadyClock::now();
  }

 private:
  std::chrono::steady_clock::time_point start_, last_;
  bool started_ = false;
};

// ---------------------------------------------------------------------------------------------
// The IMU-GPS solution as a robot reports it: GPS fixes (ENU and geodetic) and INS attitudes,
// interpolated at a time (linear, slerp), and the velocity from the fixes one second either side
// (the fixes carry white noise of about a metre, so shorter baselines give useless velocities;
// the GPS bias is correlated over a minute and cancels).
struct NavTrack {
  struct Fix {
    double t;
    Vector3d enu, geo;  // geo: lat_deg, lon_deg, alt_m
  };
  struct Att {
    double t;
    Quaterniond q;
  };
  std::deque<Fix> fixes;
  std::deque<Att> atts;

  static constexpr double kVelocityHalfSpanS = 1.0;

  // Drops what no query at or after `t` needs.
  void Trim(double t) {
    while (fixes.size() > 2 && fixes[1].t < t - kVelocityHalfSpanS - 1.0) fixes.pop_front();
    while (atts.size() > 2 && atts[1].t < t - 1.0) atts.pop_front();
  }

  template <typename D, typename V>
  static V Lerp(const D& d, double t, V (*get)(const typename D::value_type&)) {
    const auto it =
        std::upper_bound(d.begin(), d.end(), t, [](double x, const auto& s) { return x < s.t; });
    if (it == d.begin()) return get(d.front());
    if (it == d.end()) return get(d.back());
    const auto& b = *it;
    const auto& a = *(it - 1);
    const double w = b.t > a.t ? (t - a.t) / (b.t - a.t) : 0.0;
    return (1.0 - w) * get(a) + w * get(b);
  }

  void PoseAt(double t, RobotFrame& out) const {
    const Vector3d enu = Lerp(
        fixes, t, +[](const Fix& f) { return f.enu; });
    const Vector3d geo = Lerp(
        fixes, t, +[](const Fix& f) { return f.geo; });
    const auto it = std::upper_bound(atts.begin(), atts.end(), t,
                                     [](double x, const Att& s) { return x < s.t; });
    Quaterniond q;
    if (it == atts.begin()) {
      q = atts.front().q;
    } else if (it == atts.end()) {
      q = atts.back().q;
    } else {
      const Att& a = *(it - 1);
      const double w = it->t > a.t ? (t - a.t) / (it->t - a.t) : 0.0;
      q = a.q.slerp(w, it->q);
    }
    q.normalize();
    out.has_geo = true;
    out.geo.lat_deg = geo.x();
    out.geo.lon_deg = geo.y();
    out.geo.alt_m = geo.z();
    out.geo.q_enu_base = q;
    out.T_world_base = Transform3d::FromRt(q.toRotationMatrix(), enu);
    const double t_lo = std::max(fixes.front().t, t - kVelocityHalfSpanS);
    const double t_hi = std::min(fixes.back().t, t + kVelocityHalfSpanS);
    if (t_hi - t_lo >= 0.5) {
      const auto at = [&](double s) {
        return Lerp(
            fixes, s, +[](const Fix& f) { return f.enu; });
      };
      out.velocity_world = (at(t_hi) - at(t_lo)) / (t_hi - t_lo);
    } else {
      out.velocity_world.setZero();
    }
  }
};

// ---------------------------------------------------------------------------------------------
// URI: "base?k=v&k=v".
struct Uri {
  std::string base;
  std::string query;
};

Uri SplitUri(std::string_view uri) {
  const std::size_t q = uri.find('?');
  if (q == std::string_view::npos) return {std::string(uri), {}};
  return {std::string(uri.substr(0, q)), std::string(uri.substr(q + 1))};
}

// Keys every source takes.
struct CommonKeys {
  int robot = -1;
  int pace = -1;
  std::int64_t frames = -1;
};

Expected<bool> CommonKey(std::string_view key, std::string_view value, CommonKeys& k) {
  if (key == "pace") {
    TELEMESH_ASSIGN_OR_RETURN(const bool on, sim::ParseSimUrlBool(key, value));
    k.pace = on ? 1 : 0;
    return true;
  }
  if (key == "robot" || key == "frames") {
    TELEMESH_ASSIGN_OR_RETURN(const double v, sim::ParseSimUrlNumber(key, value));
    if (v < 0 || v != std::floor(v) || v > 1e12)
      return Invalid(fmt::format("robot source: {}={} is not a whole number >= 0", key, value));
    if (key == "robot") k.robot = static_cast<int>(std::min(v, 1e6));
    if (key == "frames") k.frames = static_cast<std::int64_t>(v);
    return true;
  }
  return false;
}

void Merge(const RobotSourceOptions& o, CommonKeys& k) {
  if (o.robot >= 0) k.robot = o.robot;
  if (o.pace >= 0) k.pace = o.pace;
  if (o.frames >= 0) k.frames = o.frames;
}

// ---------------------------------------------------------------------------------------------
// Live simulated robots.
class SimRobotSource final : public RobotSource {
 public:
  static Expected<std::unique_ptr<RobotSource>> Create(const sim::FleetConfig& config,
                                                       std::string scene, const CommonKeys& keys,
                                                       const Parallel& pool) {
    if (keys.robot >= config.robots) {
      return Invalid(fmt::format("sim://{}: robot={} is not in 0-{} (robots={})", scene, keys.robot,
                                 config.robots - 1, config.robots));
    }
    TELEMESH_ASSIGN_OR_RETURN(auto fleet, sim::Fleet::Create(config, pool));
    const int robot = std::max(0, keys.robot);
    // The FleetWriter's key for this robot's navigation errors: a live robot reports what its
    // log would hold.
    const std::uint64_t key =
        sim::StreamKey(config.seed, -13, static_cast<std::uint32_t>(robot), 0x1A1Au);
    std::unique_ptr<SimRobotSource> s(new SimRobotSource(config.nav, key));
    s->fleet_ = std::move(fleet);
    s->robot_ = robot;
    s->scene_ = std::move(scene);
    s->pool_ = &pool;
    s->pace_ = keys.pace != 0;
    const double rate = s->fleet_->lidar().rate_hz;
    s->steps_ = static_cast<std::int64_t>(std::ceil(config.seconds * rate - 1e-9));
    s->t_end_ = static_cast<double>(s->steps_) / rate;
    if (keys.frames >= 0) s->steps_ = std::min(s->steps_, keys.frames);
    return std::unique_ptr<RobotSource>(std::move(s));
  }

  Expected<bool> Next(RobotFrame& out) override {
    if (next_ >= steps_) return false;
    sim::Fleet& f = *fleet_;
    const sim::FleetConfig& c = f.config();
    const double rate = f.lidar().rate_hz;
    const double t0 = static_cast<double>(next_) / rate;
    const double t1 = static_cast<double>(next_ + 1) / rate;
    out.robot = static_cast<std::uint32_t>(robot_);
    out.seq = static_cast<std::uint64_t>(next_);
    out.t_s = t0;
    out.T_base_lidar = f.T_base_lidar();
    f.Scan(robot_, next_, *pool_, out.scan);
    // Navigation samples as the log has them (same streams, same end), far enough ahead to
    // interpolate at t0 and to take the velocity over the next second.
    const auto due = [&](std::int64_t n, double r, double until) {
      const double t = static_cast<double>(n) / r;
      return t <= until && t < t_end_ - 1e-9;
    };
    for (; due(imu_n_, c.nav.imu.rate_hz, t0 + 1.0 / c.nav.imu.rate_hz); ++imu_n_) {
      const double t = static_cast<double>(imu_n_) / c.nav.imu.rate_hz;
      Vector3d accel, gyro;
      f.ImuTruth(robot_, t, accel, gyro);
      sim::ImuSample sample;
      nav_.NextImu(accel, gyro, Quaterniond(f.PoseAt(robot_, t).R), sample);
      track_.atts.push_back({t, sample.q_world_base});
    }
    for (; due(gps_n_, c.nav.gps.rate_hz,
               t0 + NavTrack::kVelocityHalfSpanS + 1.0 / c.nav.gps.rate_hz);
         ++gps_n_) {
      const double t = static_cast<double>(gps_n_) / c.nav.gps.rate_hz;
      const Vector3d enu = nav_.NextGps(f.PoseAt(robot_, t).t);
      track_.fixes.push_back({t, enu, sim::EnuToGeodetic(enu, c.origin_lat_lon_alt)});
    }
    track_.PoseAt(t0, out);
    track_.Trim(t0);
    // The camera images captured during this revolution.
    std::size_t n = 0;
    for (; c.camera_hz > 0.0 && static_cast<double>(cam_n_) / c.camera_hz < t1 - 1e-9; ++cam_n_) {
      const double t = static_cast<double>(cam_n_) / c.camera_hz;
      for (int cam = 0; cam < sim::kFleetCameras; ++cam, ++n) {
        if (out.images.size() <= n) out.images.resize(n + 1);
        RobotImage& im = out.images[n];
        im.camera = cam;
        im.model = f.camera();
        im.T_base_cam = f.T_base_cam(cam);
        im.t_s = t;
        f.RenderCamera(robot_, cam, t, *pool_, im.image);
      }
    }
    out.images.resize(n);
    if (pace_) pacer_.Wait(next_, rate);
    ++next_;
    return true;
  }

  std::uint32_t robot() const override { return static_cast<std::uint32_t>(robot_); }
  double rate_hz() const override { return fleet_->lidar().rate_hz; }
  std::string Describe() const override {
    const sim::FleetConfig& c = fleet_->config();
    return fmt::format(
        "simulated robot {} of {} on the terrain (sim://{}), {} at {} Hz, cameras {} Hz{}, "
        "IMU-GPS, "
        "seed {}, {} s{}",
        robot_, c.robots, scene_, fleet_->lidar().name, fleet_->lidar().rate_hz, c.camera_hz,
        c.camera_noise ? fmt::format(" (noise {} grey levels)", c.camera_noise_dn) : "", c.seed,
        c.seconds, pace_ ? ", paced" : "");
  }

 private:
  SimRobotSource(const sim::NavNoise& noise, std::uint64_t key) : nav_(noise, key) {}
  std::unique_ptr<sim::Fleet> fleet_;
  int robot_ = 0;
  std::string scene_;
  const Parallel* pool_ = nullptr;
  bool pace_ = true;
  Pacer pacer_;
  std::int64_t steps_ = 0, next_ = 0;
  double t_end_ = 0;
  sim::NavErrors nav_;
  NavTrack track_;
  std::int64_t imu_n_ = 0, gps_n_ = 0, cam_n_ = 0;
};

Expected<std::unique_ptr<RobotSource>> OpenSimRobot(std::string_view scene, std::string_view query,
                                                    const RobotSourceOptions& options,
                                                    const Parallel& pool) {
  sim::FleetConfig c;
  CommonKeys keys;
  TELEMESH_RETURN_IF_ERROR(
      sim::ForEachSimUrlItem(query, [&](std::string_view key, std::string_view value) -> Status {
        TELEMESH_ASSIGN_OR_RETURN(const bool common, CommonKey(key, value, keys));
        if (common) return {};
        if (key == "camera_noise") {
          TELEMESH_ASSIGN_OR_RETURN(c.camera_noise, sim::ParseSimUrlBool(key, value));
          return {};
        }
        if (key != "robots" && key != "seed" && key != "seconds" && key != "speed" &&
            key != "camera_hz") {
          return Invalid(fmt::format(
              "sim://{}: unknown key '{}' (robots, robot, seed, seconds, speed, camera_hz, "
              "camera_noise, pace, frames)",
              scene, key));
        }
        TELEMESH_ASSIGN_OR_RETURN(const double v, sim::ParseSimUrlNumber(key, value));
        if (key == "robots") c.robots = static_cast<int>(std::clamp(v, -1.0, 1000.0));
        if (key == "seed") {
          if (v < 0 || v != std::floor(v))
            return Invalid(
                fmt::format("sim://{}: seed={} is not a whole number >= 0", scene, value));
          c.seed = static_cast<std::uint64_t>(v);
        }
        if (key == "seconds") c.seconds = v;
        if (key == "speed") c.speed_mps = v;
        if (key == "camera_hz") c.camera_hz = v;
        return {};
      }));
  Merge(options, keys);
  return SimRobotSource::Create(c, std::string(scene), keys, pool);
}

// ---------------------------------------------------------------------------------------------
// Fleet logs (docs/formats.md, "Fleet logs").

// The binary PCD layout io::WriteLidarPcd writes, read with the per-point fields the Lidar scan
// keeps (ring, azimuth and time, which io::ReadPcd does not keep): fields from x y z intensity ring
// azimuth t label, in that order, at their fixed sizes.
Status ReadLidarLogPcd(const fs::path& path, std::vector<std::uint8_t>& bytes, io::LidarScan& out) {
  TELEMESH_ASSIGN_OR_RETURN(bytes, io::ReadFileBytes(path));
  auto header = io::ParsePcdHeader(bytes);
  if (!header) {
    return MakeError(header.error().code,
                     fmt::format("{}: {}", path.string(), header.error().message));
  }
  if (header->encoding != io::PcdEncoding::kBinary) {
    return Invalid(
        fmt::format("{}: DATA is not binary (fleet logs write binary PCD)", path.string()));
  }
  static constexpr std::pair<const char*, int> kFields[] = {
      {"x", 4},    {"y", 4},       {"z", 4}, {"intensity", 4},
      {"ring", 2}, {"azimuth", 4}, {"t", 4}, {"label", 1}};
  int offset[8];
  std::fill(std::begin(offset), std::end(offset), -1);
  std::size_t stride = 0, next = 0;
  for (const std::string& name : header->fields) {
    while (next < 8 && name != kFields[next].first) ++next;
    if (next == 8) {
      return Invalid(
          fmt::format("{}: FIELDS has '{}' out of the Lidar log's order (x y z "
                      "intensity ring azimuth t label)",
                      path.string(), name));
    }
    offset[next] = static_cast<int>(stride);
    stride += static_cast<std::size_t>(kFields[next].second);
    ++next;
  }
  if (offset[0] != 0 || offset[1] < 0 || offset[2] < 0) {
    return Invalid(fmt::format("{}: FIELDS lacks x y z", path.string()));
  }
  const auto n = static_cast<std::size_t>(header->points);
  if (header->points < 0 || header->data_offset > bytes.size() ||
      (bytes.size() - header->data_offset) / stride < n) {
    return Invalid(fmt::format("{}: {} points of {} bytes do not fit the {} bytes of data",
                               path.string(), header->points, stride,
                               bytes.size() - std::min(bytes.size(), header->data_offset)));
  }
  out.Clear();
  out.cloud.positions.resize(n);
  if (offset[3] >= 0) out.intensity.resize(n);
  if (offset[4] >= 0) out.ring.resize(n);
  if (offset[5] >= 0) out.azimuth_deg.resize(n);
  if (offset[6] >= 0) out.time_s.resize(n);
  if (offset[7] >= 0) out.cloud.labels.resize(n);
  const std::uint8_t* p = bytes.data() + header->data_offset;
  const auto f32 = [](const std::uint8_t* q) {
    float v;
    std::memcpy(&v, q, 4);
    return v;
  };
  for (std::size_t i = 0; i < n; ++i, p += stride) {
    out.cloud.positions[i] = {f32(p), f32(p + offset[1]), f32(p + offset[2])};
    if (!out.cloud.positions[i].allFinite()) {
      return Invalid(fmt::format("{}: point {} is not finite", path.string(), i));
    }
    if (offset[3] >= 0) out.intensity[i] = f32(p + offset[3]);
    if (offset[4] >= 0) {
      std::uint16_t r;
      std::memcpy(&r, p + offset[4], 2);
      out.ring[i] = static_cast<std::uint8_t>(std::min<std::uint16_t>(r, 255));
    }
    if (offset[5] >= 0) out.azimuth_deg[i] = f32(p + offset[5]);
    if (offset[6] >= 0) out.time_s[i] = f32(p + offset[6]);
    if (offset[7] >= 0) out.cloud.labels[i] = p[offset[7]];
  }
  return {};
}

// JSON helpers whose errors name the file and the field.
struct JsonIn {
  std::string file;
  Expected<const nlohmann::json*> At(const nlohmann::json& j, const std::string& path,
                                     const char* key) const {
    if (!j.is_object() || !j.contains(key)) {
      return Invalid(fmt::format("{}: {}{} is missing", file, path, key));
    }
    return &j.at(key);
  }
  Expected<double> Number(const nlohmann::json& j, const std::string& path, const char* key) const {
    TELEMESH_ASSIGN_OR_RETURN(const nlohmann::json* v, At(j, path, key));
    if (!v->is_number() || !std::isfinite(v->get<double>())) {
      return Invalid(fmt::format("{}: {}{} = {} is not a number", file, path, key, v->dump()));
    }
    return v->get<double>();
  }
  Expected<Transform3d> Pose(const nlohmann::json& j, const std::string& path,
                             const char* key) const {
    TELEMESH_ASSIGN_OR_RETURN(const nlohmann::json* v, At(j, path, key));
    const std::string name = path + key;
    const auto numbers = [&](const char* k, std::size_t n, double* out) -> Status {
      if (!v->contains(k) || !(*v)[k].is_array() || (*v)[k].size() != n) {
        return Invalid(fmt::format("{}: {}.{} is not {} numbers", file, name, k, n));
      }
      for (std::size_t i = 0; i < n; ++i) {
        if (!(*v)[k][i].is_number())
          return Invalid(fmt::format("{}: {}.{}[{}] is not a number", file, name, k, i));
        out[i] = (*v)[k][i].get<double>();
      }
      return {};
    };
    double t[3], q[4];
    TELEMESH_RETURN_IF_ERROR(numbers("translation", 3, t));
    TELEMESH_RETURN_IF_ERROR(numbers("rotation_xyzw", 4, q));
    Quaterniond r(q[3], q[0], q[1], q[2]);
    if (!(std::abs(r.norm() - 1.0) < 1e-3)) {
      return Invalid(fmt::format("{}: {}.rotation_xyzw has norm {}, not 1", file, name, r.norm()));
    }
    r.normalize();
    return Transform3d::FromRt(r.toRotationMatrix(), Vector3d(t[0], t[1], t[2]));
  }
};

// Splits a CSV line into numbers; false on anything that is not.
bool CsvNumbers(const std::string& line, std::vector<double>& out) {
  out.clear();
  const char* p = line.c_str();
  while (*p != '\0') {
    char* end = nullptr;
    const double v = std::strtod(p, &end);
    if (end == p || !std::isfinite(v)) return false;
    out.push_back(v);
    p = end;
    if (*p == ',')
      ++p;
    else if (*p != '\0' && *p != '\r')
      return false;
    else if (*p == '\r')
      break;
  }
  return true;
}

// Reads a CSV of numbers after its header line; calls row(fields, line number).
Status ReadCsv(const fs::path& path, std::size_t columns,
               const std::function<void(const std::vector<double>&)>& row) {
  TELEMESH_ASSIGN_OR_RETURN(const std::string text, io::ReadFileText(path));
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);  // header
  std::vector<double> v;
  for (int number = 2; std::getline(in, line); ++number) {
    if (line.empty() || line == "\r") continue;
    if (!CsvNumbers(line, v) || v.size() != columns) {
      return Invalid(fmt::format("{}: line {} is not {} numbers: '{}'", path.string(), number,
                                 columns, line.substr(0, 80)));
    }
    row(v);
  }
  return {};
}

class LogRobotSource final : public RobotSource {
 public:
  static Expected<std::unique_ptr<RobotSource>> Open(const fs::path& arg, const CommonKeys& keys0) {
    CommonKeys keys = keys0;
    fs::path dir = arg, robot_dir;
    if (!io::IsFile(dir / "fleet.json")) {
      // DIR/robot_K: the robot is the folder's.
      dir = arg.parent_path();
      const std::string name = arg.filename().string();
      if (!io::IsFile(dir / "fleet.json") || name.rfind("robot_", 0) != 0) {
        return Invalid(fmt::format(
            "{}: not a fleet log (no fleet.json here or in the parent folder of a robot_K folder)",
            arg.string()));
      }
      const auto k = sim::ParseSimUrlNumber("robot folder", name.substr(6));
      if (!k || *k < 0 || *k != std::floor(*k))
        return Invalid(fmt::format("{}: '{}' is not robot_K", arg.string(), name));
      if (keys.robot >= 0 && keys.robot != static_cast<int>(*k)) {
        return Invalid(fmt::format("{}: robot={} asked for, but the folder is robot {}",
                                   arg.string(), keys.robot, *k));
      }
      keys.robot = static_cast<int>(*k);
      robot_dir = arg;
    }
    const int robot = std::max(0, keys.robot);
    std::unique_ptr<LogRobotSource> s(new LogRobotSource());
    s->robot_ = robot;
    s->pace_ = keys.pace != 0;
    s->dir_ = dir;
    // fleet.json
    const JsonIn J{(dir / "fleet.json").string()};
    TELEMESH_ASSIGN_OR_RETURN(const std::string text, io::ReadFileText(dir / "fleet.json"));
    nlohmann::json doc = nlohmann::json::parse(text, nullptr, false);
    if (doc.is_discarded() || !doc.is_object()) return Invalid(J.file + ": not a JSON object");
    if (doc.value("format", "") != "telemesh-fleet") {
      return Invalid(fmt::format("{}: format is {}, not \"telemesh-fleet\"", J.file,
                                 doc.contains("format") ? doc["format"].dump() : "missing"));
    }
    TELEMESH_ASSIGN_OR_RETURN(const nlohmann::json* lidar, J.At(doc, "", "lidar"));
    TELEMESH_ASSIGN_OR_RETURN(s->rate_hz_, J.Number(*lidar, "lidar.", "rate_hz"));
    if (!(s->rate_hz_ > 0))
      return Invalid(fmt::format("{}: lidar.rate_hz is not positive", J.file));
    TELEMESH_ASSIGN_OR_RETURN(s->T_base_lidar_, J.Pose(*lidar, "lidar.", "T_base_lidar"));
    s->lidar_name_ = lidar->value("model", "lidar");
    if (robot_dir.empty()) {
      robot_dir = dir / fmt::format("robot_{}", robot);
      if (doc.contains("robots") && doc["robots"].is_array()) {
        bool found = false;
        for (const auto& r : doc["robots"]) {
          if (r.is_object() && r.value("id", -1) == robot) {
            robot_dir = dir / r.value("folder", fmt::format("robot_{}", robot));
            found = true;
          }
        }
        if (!found) {
          return Invalid(fmt::format("{}: robot={} is not in robots (the log has {})", J.file,
                                     robot, doc["robots"].size()));
        }
      }
    }
    s->robot_dir_ = robot_dir;
    if (doc.contains("cameras")) {
      const nlohmann::json& cams = doc["cameras"];
      if (!cams.is_array()) return Invalid(J.file + ": cameras is not an array");
      for (std::size_t i = 0; i < cams.size(); ++i) {
        const std::string p = fmt::format("cameras[{}].", i);
        Camera cam;
        PinholeIntrinsics& k = cam.model.intrinsics;
        TELEMESH_ASSIGN_OR_RETURN(const double w, J.Number(cams[i], p, "width"));
        TELEMESH_ASSIGN_OR_RETURN(const double h, J.Number(cams[i], p, "height"));
        k.width = static_cast<int>(std::clamp(w, 0.0, 1e5));
        k.height = static_cast<int>(std::clamp(h, 0.0, 1e5));
        TELEMESH_ASSIGN_OR_RETURN(k.fx, J.Number(cams[i], p, "fx"));
        TELEMESH_ASSIGN_OR_RETURN(k.fy, J.Number(cams[i], p, "fy"));
        TELEMESH_ASSIGN_OR_RETURN(k.cx, J.Number(cams[i], p, "cx"));
        TELEMESH_ASSIGN_OR_RETURN(k.cy, J.Number(cams[i], p, "cy"));
        if (Status st = k.Validate(); !st) {
          return Invalid(fmt::format("{}: {} {}", J.file, p, st.error().message));
        }
        TELEMESH_ASSIGN_OR_RETURN(cam.T_base_cam, J.Pose(cams[i], p, "T_base_cam"));
        cam.folder = cams[i].value("folder", fmt::format("cam{}", i));
        s->cameras_.push_back(std::move(cam));
      }
    }
    // frames.csv: a lidar line starts each revolution; the camera lines after it are its images.
    {
      const fs::path path = robot_dir / "frames.csv";
      TELEMESH_ASSIGN_OR_RETURN(const std::string frames, io::ReadFileText(path));
      std::istringstream in(frames);
      std::string line;
      std::getline(in, line);
      for (int number = 2; std::getline(in, line); ++number) {
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty()) continue;
        const std::size_t c1 = line.find(','), c2 = line.find(',', c1 + 1);
        char* end = nullptr;
        const double t = std::strtod(line.c_str(), &end);
        if (c1 == std::string::npos || c2 == std::string::npos || end != line.c_str() + c1 ||
            !std::isfinite(t)) {
          return Invalid(fmt::format("{}: line {} is not t_s,sensor,file: '{}'", path.string(),
                                     number, line.substr(0, 80)));
        }
        const std::string sensor = line.substr(c1 + 1, c2 - c1 - 1), file = line.substr(c2 + 1);
        if (sensor == "lidar") {
          s->steps_.push_back({t, file, {}});
        } else if (sensor.rfind("cam", 0) == 0) {
          const auto cam = sim::ParseSimUrlNumber("camera", sensor.substr(3));
          if (!cam || *cam < 0 || static_cast<std::size_t>(*cam) >= s->cameras_.size() ||
              s->steps_.empty()) {
            return Invalid(
                fmt::format("{}: line {}: camera '{}' is not in fleet.json's cameras "
                            "or comes before the first lidar line",
                            path.string(), number, sensor));
          }
          s->steps_.back().images.push_back({static_cast<int>(*cam), t, file});
        } else {
          return Invalid(fmt::format("{}: line {}: sensor '{}' is not lidar or camN", path.string(),
                                     number, sensor));
        }
      }
      if (s->steps_.empty()) return Invalid(path.string() + ": no lidar lines");
    }
    // imu.csv (the INS attitude in its last four columns) and gps.csv.
    TELEMESH_RETURN_IF_ERROR(ReadCsv(robot_dir / "imu.csv", 11, [&](const std::vector<double>& v) {
      s->track_.atts.push_back({v[0], Quaterniond(v[10], v[7], v[8], v[9]).normalized()});
    }));
    TELEMESH_RETURN_IF_ERROR(ReadCsv(robot_dir / "gps.csv", 7, [&](const std::vector<double>& v) {
      s->track_.fixes.push_back({v[0], Vector3d(v[4], v[5], v[6]), Vector3d(v[1], v[2], v[3])});
    }));
    if (s->track_.atts.empty() || s->track_.fixes.empty()) {
      return Invalid(
          fmt::format("{}: imu.csv or gps.csv has no samples (the frames need the "
                      "IMU-GPS poses)",
                      robot_dir.string()));
    }
    const auto sorted = [](const auto& d) {
      return std::is_sorted(d.begin(), d.end(),
                            [](const auto& a, const auto& b) { return a.t < b.t; });
    };
    if (!sorted(s->track_.atts) || !sorted(s->track_.fixes)) {
      return Invalid(robot_dir.string() + ": imu.csv or gps.csv goes back in time");
    }
    s->end_ = keys.frames >= 0 ? std::min(s->steps_.size(), static_cast<std::size_t>(keys.frames))
                               : s->steps_.size();
    return std::unique_ptr<RobotSource>(std::move(s));
  }

  Expected<bool> Next(RobotFrame& out) override {
    if (next_ >= end_) return false;
    const Step& step = steps_[next_];
    out.robot = static_cast<std::uint32_t>(robot_);
    out.seq = next_;
    out.t_s = step.t;
    out.T_base_lidar = T_base_lidar_;
    TELEMESH_RETURN_IF_ERROR(ReadLidarLogPcd(robot_dir_ / step.lidar, bytes_, out.scan));
    track_.PoseAt(step.t, out);
    out.images.resize(step.images.size());
    for (std::size_t i = 0; i < step.images.size(); ++i) {
      const StepImage& si = step.images[i];
      RobotImage& im = out.images[i];
      const Camera& cam = cameras_[static_cast<std::size_t>(si.camera)];
      im.camera = si.camera;
      im.model = cam.model;
      im.T_base_cam = cam.T_base_cam;
      im.t_s = si.t;
      const fs::path path = robot_dir_ / si.file;
      TELEMESH_ASSIGN_OR_RETURN(bytes_, io::ReadFileBytes(path));
      if (Status st = io::DecodeJpegInto(bytes_, im.image); !st) {
        return MakeError(st.error().code, fmt::format("{}: {}", path.string(), st.error().message));
      }
      if (im.image.width() != cam.model.intrinsics.width ||
          im.image.height() != cam.model.intrinsics.height) {
        return Invalid(fmt::format("{}: {}x{} pixels, fleet.json's camera has {}x{}", path.string(),
                                   im.image.width(), im.image.height(), cam.model.intrinsics.width,
                                   cam.model.intrinsics.height));
      }
    }
    if (pace_) pacer_.Wait(static_cast<std::int64_t>(next_), rate_hz_);
    ++next_;
    return true;
  }

  std::uint32_t robot() const override { return static_cast<std::uint32_t>(robot_); }
  double rate_hz() const override { return rate_hz_; }
  std::string Describe() const override {
    return fmt::format(
        "fleet log {} robot {}: {} revolutions of {} at {} Hz, {} cameras, IMU-GPS{}",
        dir_.string(), robot_, end_, lidar_name_, rate_hz_, cameras_.size(),
        pace_ ? ", paced" : "");
  }

 private:
  struct Camera {
    CameraModel model;
    Transform3d T_base_cam;
    std::string folder;
  };
  struct StepImage {
    int camera;
    double t;
    std::string file;
  };
  struct Step {
    double t;
    std::string lidar;
    std::vector<StepImage> images;
  };
  LogRobotSource() = default;
  int robot_ = 0;
  bool pace_ = true;
  Pacer pacer_;
  fs::path dir_, robot_dir_;
  double rate_hz_ = 10;
  std::string lidar_name_;
  Transform3d T_base_lidar_;
  std::vector<Camera> cameras_;
  std::vector<Step> steps_;
  std::size_t next_ = 0, end_ = 0;
  NavTrack track_;
  std::vector<std::uint8_t> bytes_;
};

// ---------------------------------------------------------------------------------------------
// KITTI folders: velodyne/*.bin, poses from a file, image_02/ with calib.txt.

// KITTI odometry calib.txt: "P2: 12 numbers" (rectified camera 2's projection) and "Tr: 12 numbers"
// (Velodyne to rectified camera 0). Camera 2 = [I | K^-1 P2[:, 3]] * Tr.
Status ReadKittiCalib(const fs::path& path, PinholeIntrinsics& k, Transform3d& T_velo_cam2) {
  TELEMESH_ASSIGN_OR_RETURN(const std::string text, io::ReadFileText(path));
  std::istringstream in(text);
  std::string line;
  Eigen::Matrix<double, 3, 4> P = Eigen::Matrix<double, 3, 4>::Zero(), Tr = P;
  bool have_p = false, have_tr = false;
  while (std::getline(in, line)) {
    const std::size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = line.substr(0, colon);
    if (key != "P2" && key != "Tr" && key != "Tr_velo_to_cam") continue;
    std::istringstream values(line.substr(colon + 1));
    Eigen::Matrix<double, 3, 4> m;
    for (int i = 0; i < 12; ++i) {
      if (!(values >> m(i / 4, i % 4)) || !std::isfinite(m(i / 4, i % 4))) {
        return Invalid(fmt::format("{}: {} does not have 12 numbers", path.string(), key));
      }
    }
    if (key == "P2") {
      P = m;
      have_p = true;
    } else {
      Tr = m;
      have_tr = true;
    }
  }
  if (!have_p || !have_tr) {
    return Invalid(fmt::format("{}: lacks {} (KITTI odometry calib.txt has P2: and Tr:)",
                               path.string(), have_p ? "Tr" : "P2"));
  }
  const Eigen::Matrix3d K = P.leftCols<3>();
  if (!(K(0, 0) > 0 && K(1, 1) > 0)) {
    return Invalid(fmt::format("{}: P2's focal lengths {} {} are not positive", path.string(),
                               K(0, 0), K(1, 1)));
  }
  k.fx = K(0, 0);
  k.fy = K(1, 1);
  k.cx = K(0, 2);
  k.cy = K(1, 2);
  const Vector3d t2 = K.inverse() * P.col(3);
  const Eigen::Matrix3d R = Tr.leftCols<3>();
  if (!((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() < 1e-3)) {
    return Invalid(fmt::format("{}: Tr's rotation is not orthonormal", path.string()));
  }
  const Transform3d T_cam0_velo = Transform3d::FromRt(R, Tr.col(3));
  const Transform3d T_cam2_cam0 = Transform3d::FromRt(Eigen::Matrix3d::Identity(), t2);
  T_velo_cam2 = (T_cam2_cam0 * T_cam0_velo).Inverse();
  return {};
}

class KittiRobotSource final : public RobotSource {
 public:
  static Expected<std::unique_ptr<RobotSource>> Open(const fs::path& dir, const CommonKeys& keys,
                                                     std::string poses, std::string calib,
                                                     double rate_hz) {
    std::unique_ptr<KittiRobotSource> s(new KittiRobotSource());
    s->dir_ = dir;
    s->robot_ = std::max(0, keys.robot);
    s->pace_ = keys.pace != 0;
    s->rate_hz_ = rate_hz > 0 ? rate_hz : 10.0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir / "velodyne", ec)) {
      if (e.is_regular_file() && e.path().extension() == ".bin") s->scans_.push_back(e.path());
    }
    if (ec || s->scans_.empty()) {
      return Invalid(fmt::format("{}: no velodyne/*.bin scans", dir.string()));
    }
    std::sort(s->scans_.begin(), s->scans_.end());
    if (poses.empty()) {
      return Invalid(fmt::format(
          "{}: a KITTI folder has no IMU-GPS, so its scans need poses: give poses=FILE (KITTI 3x4 "
          "poses, one line per scan, or a TUM trajectory)",
          dir.string()));
    }
    // Scan times: times.txt (seconds, one per scan) when present, else index / rate.
    s->times_.resize(s->scans_.size());
    for (std::size_t i = 0; i < s->scans_.size(); ++i)
      s->times_[i] = static_cast<double>(i) / s->rate_hz_;
    if (io::IsFile(dir / "times.txt")) {
      std::vector<double> t;
      TELEMESH_RETURN_IF_ERROR(ReadCsvLines(
          dir / "times.txt", [&](const std::vector<double>& v) { t.push_back(v[0]); }));
      if (t.size() < s->scans_.size()) {
        return Invalid(fmt::format("{}: {} times for {} scans", (dir / "times.txt").string(),
                                   t.size(), s->scans_.size()));
      }
      t.resize(s->scans_.size());
      s->times_ = t;
    }
    // Poses: 12 numbers per line is KITTI, 8 is TUM.
    const fs::path ppath =
        fs::path(poses).is_absolute() || io::IsFile(poses) ? fs::path(poses) : dir / poses;
    TELEMESH_ASSIGN_OR_RETURN(const std::string ptext, io::ReadFileText(ppath));
    int columns = 0;
    {
      std::istringstream in(ptext);
      for (std::string line; std::getline(in, line);) {
        if (line.empty() || line[0] == '#') continue;
        std::istringstream l(line);
        double v;
        while (l >> v) ++columns;
        break;
      }
    }
    if (columns == 12) {
      TELEMESH_ASSIGN_OR_RETURN(s->poses_, io::ParseKittiPoses(ptext, ppath.string()));
      if (s->poses_.size() < s->scans_.size()) {
        return Invalid(fmt::format("{}: {} poses for {} scans in {}", ppath.string(),
                                   s->poses_.size(), s->scans_.size(),
                                   (dir / "velodyne").string()));
      }
    } else if (columns == 8) {
      TELEMESH_ASSIGN_OR_RETURN(const auto tum, io::ParseTumTrajectory(ptext, ppath.string()));
      for (std::size_t i = 0; i < s->scans_.size(); ++i) {
        const auto T = io::InterpolatePose(
            tum, static_cast<std::int64_t>(std::llround(s->times_[i] * 1e9)), 1'000'000'000);
        if (!T) {
          return Invalid(fmt::format("{}: no pose at scan {} (t = {:.6f} s)", ppath.string(), i,
                                     s->times_[i]));
        }
        s->poses_.push_back(*T);
      }
    } else {
      return Invalid(
          fmt::format("{}: lines have {} numbers, neither KITTI poses (12) nor a TUM "
                      "trajectory (8)",
                      ppath.string(), columns));
    }
    if (!calib.empty() && io::IsDir(dir / "image_02")) {
      const fs::path cpath =
          fs::path(calib).is_absolute() || io::IsFile(calib) ? fs::path(calib) : dir / calib;
      TELEMESH_RETURN_IF_ERROR(ReadKittiCalib(cpath, s->camera_.intrinsics, s->T_base_cam_));
      s->images_ = true;
    }
    s->end_ = keys.frames >= 0 ? std::min(s->scans_.size(), static_cast<std::size_t>(keys.frames))
                               : s->scans_.size();
    return std::unique_ptr<RobotSource>(std::move(s));
  }

  Expected<bool> Next(RobotFrame& out) override {
    if (next_ >= end_) return false;
    out.robot = static_cast<std::uint32_t>(robot_);
    out.seq = next_;
    out.t_s = times_[next_];
    out.has_geo = false;
    out.geo = GeoPose();
    // Poses are of the Lidar: base_link is the Lidar frame.
    out.T_base_lidar = Transform3d::Identity();
    out.T_world_base = poses_[next_];
    out.velocity_world.setZero();
    if (next_ > 0 && times_[next_] > times_[next_ - 1]) {
      out.velocity_world =
          (poses_[next_].t - poses_[next_ - 1].t) / (times_[next_] - times_[next_ - 1]);
    }
    TELEMESH_ASSIGN_OR_RETURN(out.scan, io::ReadLidarBin(scans_[next_]));
    out.images.clear();
    if (images_) {
      const fs::path png = dir_ / "image_02" / (scans_[next_].stem().string() + ".png");
      if (io::IsFile(png)) {
        out.images.resize(1);
        RobotImage& im = out.images[0];
        TELEMESH_ASSIGN_OR_RETURN(bytes_, io::ReadFileBytes(png));
        if (Status st = io::DecodePngRgbInto(bytes_, im.image); !st) {
          return MakeError(st.error().code,
                           fmt::format("{}: {}", png.string(), st.error().message));
        }
        im.camera = 2;
        im.model = camera_;
        im.model.intrinsics.width = im.image.width();
        im.model.intrinsics.height = im.image.height();
        im.T_base_cam = T_base_cam_;
        im.t_s = out.t_s;
      }
    }
    if (pace_) pacer_.Wait(static_cast<std::int64_t>(next_), rate_hz_);
    ++next_;
    return true;
  }

  std::uint32_t robot() const override { return static_cast<std::uint32_t>(robot_); }
  double rate_hz() const override { return rate_hz_; }
  std::string Describe() const override {
    return fmt::format("KITTI folder {}: {} scans at {} Hz with poses{}{}", dir_.string(), end_,
                       rate_hz_, images_ ? ", image_02" : ", no images", pace_ ? ", paced" : "");
  }

 private:
  KittiRobotSource() = default;
  static Status ReadCsvLines(const fs::path& path,
                             const std::function<void(const std::vector<double>&)>& row) {
    TELEMESH_ASSIGN_OR_RETURN(const std::string text, io::ReadFileText(path));
    std::istringstream in(text);
    std::string line;
    std::vector<double> v;
    for (int number = 1; std::getline(in, line); ++number) {
      if (line.empty() || line == "\r") continue;
      if (!CsvNumbers(line, v) || v.size() != 1) {
        return Invalid(fmt::format("{}: line {} is not a time in seconds: '{}'", path.string(),
                                   number, line.substr(0, 80)));
      }
      row(v);
    }
    return {};
  }
  fs::path dir_;
  int robot_ = 0;
  bool pace_ = true;
  Pacer pacer_;
  double rate_hz_ = 10;
  std::vector<fs::path> scans_;
  std::vector<double> times_;
  std::vector<Transform3d> poses_;
  bool images_ = false;
  CameraModel camera_;
  Transform3d T_base_cam_;
  std::size_t next_ = 0, end_ = 0;
  std::vector<std::uint8_t> bytes_;
};

}  // namespace

Expected<std::unique_ptr<RobotSource>> OpenRobotSource(std::string_view uri,
                                                       const RobotSourceOptions& options,
                                                       const Parallel& pool) {
  const Uri u = SplitUri(uri);
  for (const std::string_view scene : {std::string_view("terrain"), std::string_view("fleet")}) {
    if (u.base == fmt::format("sim://{}", scene))
      return OpenSimRobot(scene, u.query, options, pool);
  }
  if (u.base.rfind("sim://", 0) == 0) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("robot source {}: the robots live on sim://terrain and "
                                 "sim://fleet (the other scenes are RGB-D sources)",
                                 u.base));
  }
  CommonKeys keys;
  std::string poses = options.poses, calib = options.calib;
  std::string uri_poses, uri_calib;
  TELEMESH_RETURN_IF_ERROR(
      sim::ForEachSimUrlItem(u.query, [&](std::string_view key, std::string_view value) -> Status {
        TELEMESH_ASSIGN_OR_RETURN(const bool common, CommonKey(key, value, keys));
        if (common) return {};
        if (key == "poses") {
          uri_poses = std::string(value);
        } else if (key == "calib") {
          uri_calib = std::string(value);
        } else {
          return Invalid(
              fmt::format("robot source {}: unknown key '{}' (robot, pace, frames, "
                          "poses, calib)",
                          u.base, key));
        }
        return {};
      }));
  Merge(options, keys);
  if (poses.empty()) poses = uri_poses;
  if (calib.empty()) calib = uri_calib;
  const fs::path path(u.base);
  if (!io::IsDir(path)) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("robot source {}: not a folder (a fleet log, a robot_K folder of "
                                 "one, or a KITTI folder with velodyne/), nor sim://terrain or "
                                 "sim://fleet",
                                 u.base));
  }
  if (io::IsDir(path / "velodyne")) {
    return KittiRobotSource::Open(path, keys, poses, calib, options.rate_hz);
  }
  return LogRobotSource::Open(path, keys);
}

}  // namespace telemesh::fleet
