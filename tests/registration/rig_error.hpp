// Error of a calibrated rig against the truth, as the calibration tests measure it.
#pragma once

#include <numbers>
#include <utility>

#include "telemesh/core/frame.hpp"

namespace telemesh::registration::testing {

// Camera i's pose relative to camera 0 (the gauge every method shares) against the truth:
// degrees, metres.
inline std::pair<double, double> RelativeError(const Rig& estimate, const Rig& truth,
                                               std::size_t i = 1) {
  const Transform3d e = estimate.sensors[0].T_rig_depth.Inverse() * estimate.sensors[i].T_rig_depth;
  const Transform3d t = truth.sensors[0].T_rig_depth.Inverse() * truth.sensors[i].T_rig_depth;
  return {RotationAngleRad(e, t) * 180.0 / std::numbers::pi, TranslationDistance(e, t)};
}

}  // namespace telemesh::registration::testing
