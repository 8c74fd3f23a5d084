#include "telemesh/core/frame.hpp"

#include <cmath>
#include <set>

#include <fmt/format.h>

namespace telemesh {

bool SensorCalibration::ColorRegistered() const {
  const PinholeIntrinsics& d = depth_camera.intrinsics;
  const PinholeIntrinsics& c = color_camera.intrinsics;
  return c.width == d.width && c.height == d.height && c.fx == d.fx && c.fy == d.fy &&
         c.cx == d.cx && c.cy == d.cy && color_camera.distortion == depth_camera.distortion &&
         T_color_depth.R.isIdentity(0) && T_color_depth.t.isZero(0);
}

Expected<std::size_t> Rig::Find(const std::string& name) const {
  for (std::size_t i = 0; i < sensors.size(); ++i) {
    if (sensors[i].name == name) return i;
  }
  return MakeError(ErrorCode::kNotFound, fmt::format("rig has no sensor named '{}'", name));
}

Status Rig::Validate() const {
  if (sensors.empty()) return MakeError(ErrorCode::kInvalidArgument, "rig has no sensors");
  std::set<std::string> names;
  for (std::size_t i = 0; i < sensors.size(); ++i) {
    const SensorCalibration& s = sensors[i];
    const std::string where = fmt::format("sensors[{}] ({})", i, s.name);
    if (s.name.empty())
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("sensors[{}]: name is empty", i));
    if (!names.insert(s.name).second) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("{}: name is used by an earlier sensor", where));
    }
    if (auto st = s.depth_camera.Validate(); !st)
      return Unexpected(st.error().WithContext(where + ": depth_camera"));
    if (auto st = s.color_camera.Validate(); !st)
      return Unexpected(st.error().WithContext(where + ": color_camera"));
    if (!s.T_rig_depth.R.allFinite() || !s.T_rig_depth.t.allFinite()) {
      return MakeError(ErrorCode::kOutOfRange,
                       fmt::format("{}: T_rig_depth has a non-finite entry", where));
    }
    if (!s.T_color_depth.R.allFinite() || !s.T_color_depth.t.allFinite()) {
      return MakeError(ErrorCode::kOutOfRange,
                       fmt::format("{}: T_color_depth has a non-finite entry", where));
    }
    if (!(s.depth_units_per_m > 0) || !std::isfinite(s.depth_units_per_m)) {
      return MakeError(ErrorCode::kOutOfRange,
                       fmt::format("{}: depth_units_per_m: {} is not a positive scale", where,
                                   s.depth_units_per_m));
    }
  }
  return {};
}

}  // namespace telemesh
