#include "telemesh/sim/sim_source.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>

#include <fmt/format.h>

namespace telemesh::sim {
Expected<double> ParseSimUrlNumber(std::string_view key, std::string_view value) {
  const std::string s(value);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("sim url: {}={} is not a number", key, value));
  }
  return v;
}

Expected<bool> ParseSimUrlBool(std::string_view key, std::string_view value) {
  if (value == "1" || value == "true" || value == "on") return true;
  if (value == "0" || value == "false" || value == "off") return false;
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("sim url: {}={} is not 0 or 1", key, value));
}

Status ForEachSimUrlItem(std::string_view query, const SimUrlItemFn& on_item) {
  while (!query.empty()) {
    const std::size_t amp = query.find('&');
    const std::string_view item = query.substr(0, amp);
    query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
    if (item.empty()) continue;
    const std::size_t eq = item.find('=');
    if (eq == std::string_view::npos) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("sim url: '{}' is not key=value", item));
    }
    const std::string_view key = item.substr(0, eq), value = item.substr(eq + 1);
    TELEMESH_RETURN_IF_ERROR(on_item(key, value));
  }
  return {};
}

namespace {

Expected<double> ParseNumber(std::string_view key, std::string_view value) {
  return ParseSimUrlNumber(key, value);
}
Expected<bool> ParseBool(std::string_view key, std::string_view value) {
  return ParseSimUrlBool(key, value);
}
Status ForEachQueryItem(std::string_view query, const SimUrlItemFn& on_item) {
  return ForEachSimUrlItem(query, on_item);
}

}  // namespace

Expected<StudioConfig> ParseSimUrl(std::string_view url, std::int64_t* frames) {
  constexpr std::string_view kScheme = "sim://";
  if (url.substr(0, kScheme.size()) != kScheme) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("'{}' does not start with sim://", url));
  }
  std::string_view rest = url.substr(kScheme.size());
  const std::size_t q = rest.find('?');
  const std::string_view scene = rest.substr(0, q);
  if (scene != "studio") {
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("sim url: scene '{}' is not a studio (sim://room and sim://floor open the "
                    "hand-held scans; sim://terrain and sim://fleet are Lidar robots, not RGB-D "
                    "sources: stream one with `telemesh fleet robot --source "
                    "sim://terrain?robot=K`)",
                    scene));
  }
  StudioConfig c;
  if (frames) *frames = -1;
  std::string_view query = q == std::string_view::npos ? std::string_view() : rest.substr(q + 1);
  TELEMESH_RETURN_IF_ERROR(
      ForEachQueryItem(query, [&](std::string_view key, std::string_view value) -> Status {
        if (key == "rig") {
          c.rig = std::string(value);
        } else if (key == "profile") {
          c.profile = std::string(value);
        } else if (key == "motion") {
          TELEMESH_ASSIGN_OR_RETURN(c.motion, ParseMotion(value));
        } else if (key == "color") {
          TELEMESH_ASSIGN_OR_RETURN(c.color, ParseColorMode(value));
        } else if (key == "noise") {
          TELEMESH_ASSIGN_OR_RETURN(c.noise, ParseBool(key, value));
        } else if (key == "distortion") {
          TELEMESH_ASSIGN_OR_RETURN(c.distortion, ParseBool(key, value));
        } else {
          TELEMESH_ASSIGN_OR_RETURN(const double v, ParseNumber(key, value));
          if (key == "seed" && v >= 0) {
            c.seed = static_cast<std::uint64_t>(v);
          } else if (key == "people") {
            c.people = static_cast<int>(v);
          } else if (key == "ball_radius") {
            c.ball_radius_m = v;
          } else if (key == "height") {
            c.height_m = v;
          } else if (key == "fps") {
            c.fps = v;
          } else if (key == "color_scale") {
            c.color_scale = v;
          } else if (key == "body_voxel") {
            c.body_voxel_m = v;
          } else if (key == "jitter_ms") {
            c.jitter_ms = v;
          } else if (key == "offset_ms") {
            c.offset_ms = v;
          } else if (key == "perturb_rot_deg") {
            c.perturb_rot_deg = v;
          } else if (key == "perturb_trans_m") {
            c.perturb_trans_m = v;
          } else if (key == "frames") {
            if (frames) *frames = static_cast<std::int64_t>(v);
          } else {
            return MakeError(ErrorCode::kInvalidArgument,
                             fmt::format("sim url: unknown key '{}'", key));
          }
        }
        return {};
      }));
  return c;
}

Expected<std::unique_ptr<SimSource>> SimSource::Create(const StudioConfig& config,
                                                       std::int64_t frames, const Parallel& pool) {
  std::unique_ptr<SimSource> s(new SimSource());
  TELEMESH_ASSIGN_OR_RETURN(s->studio_, Studio::Create(config, pool));
  s->frames_ = frames < 0 ? -1 : frames;
  s->pool_ = &pool;
  return s;
}

Expected<bool> SimSource::Next(FrameSet& out) {
  if (frames_ >= 0 && next_ >= frames_) return false;
  TELEMESH_RETURN_IF_ERROR(studio_->Render(next_, *pool_, out));
  ++next_;
  return true;
}

std::string SimSource::Describe() const {
  const StudioConfig& c = studio_->config();
  return fmt::format("simulated studio, rig {}, {} sensors, profile {}, motion {}, seed {}", c.rig,
                     rig().size(), c.profile, MotionName(c.motion), c.seed);
}

Expected<std::unique_ptr<RoomSource>> RoomSource::Create(const RoomScanConfig& config,
                                                         std::int64_t frames,
                                                         const Parallel& pool) {
  std::unique_ptr<RoomSource> s(new RoomSource());
  TELEMESH_ASSIGN_OR_RETURN(s->scan_, RoomScan::Create(config, pool));
  SensorCalibration cal;
  cal.name = "cam0";
  cal.depth_camera = s->scan_->profile().depth_camera;
  cal.color_camera = cal.depth_camera;
  cal.depth_units_per_m = s->scan_->profile().depth_units_per_m;
  cal.min_depth_m = s->scan_->profile().min_depth_m;
  cal.max_depth_m = s->scan_->profile().max_depth_m;
  s->rig_.sensors.push_back(cal);
  if (config.imu) s->rig_.T_rig_imu = Transform3d::Identity();  // the IMU sits at the camera
  s->frames_ = frames < 0 ? -1 : frames;
  s->pool_ = &pool;
  return s;
}

Expected<bool> RoomSource::Next(FrameSet& out) {
  if (frames_ >= 0 && next_ >= frames_) return false;
  out.frames.resize(1);
  Transform3d T_world_cam;
  TELEMESH_RETURN_IF_ERROR(scan_->Render(next_, *pool_, out.frames[0], T_world_cam));
  TELEMESH_RETURN_IF_ERROR(scan_->ImuSince(next_, out.imu));
  out.index = next_;
  out.t_ns = out.frames[0].t_capture_ns;
  out.T_world_rig_gt = T_world_cam;
  ++next_;
  return true;
}

std::string RoomSource::Describe() const {
  const RoomScanConfig& c = scan_->config();
  return fmt::format("simulated {} scan, hand-held {}{}, seed {}",
                     c.floor
                         ? fmt::format("floor ({:.0f} m^2, {} rooms)", scan_->floor().floor_area_m2,
                                       scan_->floor().rooms.size())
                         : std::string("room"),
                     c.profile, c.imu ? " with IMU" : "", c.seed);
}

namespace {

Expected<std::unique_ptr<FrameSource>> OpenRoomSource(std::string_view query, bool floor,
                                                      const Parallel& pool) {
  RoomScanConfig c;
  c.floor = floor;
  std::int64_t frames = -1;
  TELEMESH_RETURN_IF_ERROR(
      ForEachQueryItem(query, [&](std::string_view key, std::string_view value) -> Status {
        if (key == "profile") {
          c.profile = std::string(value);
        } else if (key == "noise") {
          TELEMESH_ASSIGN_OR_RETURN(c.noise, ParseBool(key, value));
        } else if (key == "distortion") {
          TELEMESH_ASSIGN_OR_RETURN(c.distortion, ParseBool(key, value));
        } else if (key == "imu") {
          TELEMESH_ASSIGN_OR_RETURN(c.imu, ParseBool(key, value));
        } else if (key == "seed" || key == "fps" || key == "frames" || key == "imu_hz" ||
                   (floor && key == "area")) {
          TELEMESH_ASSIGN_OR_RETURN(const double v, ParseNumber(key, value));
          if (key == "seed") c.seed = static_cast<std::uint64_t>(std::max(0.0, v));
          if (key == "fps") c.fps = v;
          if (key == "frames") frames = static_cast<std::int64_t>(v);
          if (key == "imu_hz") c.imu_noise.rate_hz = v;
          if (key == "area") c.floor_config.area_m2 = v;
        } else {
          return MakeError(
              ErrorCode::kInvalidArgument,
              fmt::format("sim url: unknown key '{}' for the {}", key, floor ? "floor" : "room"));
        }
        return {};
      }));
  TELEMESH_ASSIGN_OR_RETURN(std::unique_ptr<RoomSource> source,
                            RoomSource::Create(c, frames, pool));
  return std::unique_ptr<FrameSource>(std::move(source));
}

}  // namespace

Expected<std::unique_ptr<FrameSource>> OpenSimSource(std::string_view url, const Parallel& pool) {
  for (const std::string_view scene :
       {std::string_view("sim://room"), std::string_view("sim://floor")}) {
    const std::size_t n = scene.size();
    if (url.substr(0, n) == scene && (url.size() == n || url[n] == '?')) {
      return OpenRoomSource(url.size() > n + 1 ? url.substr(n + 1) : std::string_view(),
                            scene == "sim://floor", pool);
    }
  }
  std::int64_t frames = -1;
  TELEMESH_ASSIGN_OR_RETURN(StudioConfig config, ParseSimUrl(url, &frames));
  TELEMESH_ASSIGN_OR_RETURN(std::unique_ptr<SimSource> source,
                            SimSource::Create(config, frames, pool));
  return std::unique_ptr<FrameSource>(std::move(source));
}

}  // namespace telemesh::sim
