// The `floor` scene: a storey of furnished rooms on both sides of a corridor, joined by doorways
// (walls, floor, ceiling, open doors; the studio room's furniture), about 200 m^2 by default, and a
// hand-held camera's walk through every room. For measuring scanning at scale: the exact surface is
// the ground truth, and the geometry is chunked so that renderers draw only what the camera sees.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/sim/kinematics.hpp"
#include "telemesh/sim/scene.hpp"

namespace telemesh::sim {

struct FloorConfig {
  double area_m2 = 200.0;  // interior floor area of the rooms and the corridor, [30, 2000]
  std::uint64_t seed = 1;  // room sizes, doors, furniture
  double walk_mps = 0.5;   // peak walking speed
  double turn_dps = 40.0;  // peak turning rate
};

struct FloorRoom {
  Aabb interior;                // floor (z = 0) to ceiling
  Eigen::Vector2f door_centre;  // the middle of its doorway, in the corridor wall
  Eigen::Vector2f inward;       // unit: from the corridor into the room
  Eigen::Vector2f entry;        // where the walk is once through the door, past the door leaf
  Eigen::Vector2f stand;        // where the walk stops to look around (free of furniture)
};

// One stretch of the walk: from p0 facing yaw0 to p1 facing yaw1 (radians from +x,
// counter-clockwise), in [t0, t1] seconds, eased in and out (C-infinity, at rest at both ends).
struct WalkLeg {
  double t0 = 0, t1 = 0;
  Eigen::Vector2d p0, p1;
  double yaw0 = 0, yaw1 = 0;
};

struct FloorScene {
  SceneGeometry geometry;  // with chunks (each wall part, floor, ceiling, piece of furniture)
  std::vector<FloorRoom> rooms;
  Aabb corridor;
  double floor_area_m2 = 0;   // rooms + corridor, as built
  std::vector<WalkLeg> walk;  // starts and ends at the same pose: the walk repeats smoothly
  double duration_s = 0;      // of one walk
  // Periods of the camera's height and tilt oscillations: whole fractions of duration_s.
  double height_period_s = 7.0, tilt_period_s = 6.5;
};

// Rooms on both sides of a 1.6 m corridor, each 4.2-5 m deep, their widths (seeded) scaled so the
// interior area is `area_m2`; ceilings at 2.8 m, walls 12 cm thick, doors 0.9 m x 2.1 m opened
// into the room. Errors name the field and value.
Expected<FloorScene> BuildFloor(const FloorConfig& config);

// The walk's camera pose (T_world_cam, OpenCV axes) at t, without tremor: through the corridor and
// into every room, turning a full circle at each room's stand, the height 1.35-1.55 m and the view
// tilting between 26 degrees down and 9 degrees up; periodic with duration_s. With kin::Jet, its
// exact first and second derivatives too.
kin::Pose<double> WalkPose(const FloorScene& floor, double t_s);
kin::Pose<kin::Jet> WalkPose(const FloorScene& floor, kin::Jet t_s);

}  // namespace telemesh::sim
