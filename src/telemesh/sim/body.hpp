// The parametric person of the virtual studio: a smooth-blended body meshed once at rest pose,
// bound to a small skeleton and animated by linear blend skinning, so the skinned mesh is the exact
// ground-truth surface each frame.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::sim {

// Bones of the skeleton, parents before children.
enum Bone : std::uint8_t {
  kPelvis,
  kSpine,
  kChest,
  kNeck,
  kHead,
  kUpperArmL,
  kForearmL,
  kHandL,
  kUpperArmR,
  kForearmR,
  kHandR,
  kThighL,
  kShinL,
  kFootL,
  kThighR,
  kShinR,
  kFootR,
  kNumBones
};

// Surface materials; they choose the procedural texture and the albedo that drives time-of-flight
// dropouts.
enum class Material : std::uint8_t {
  kSkin,
  kHair,
  kShirt,
  kTrousers,
  kShoes,
  kFloor,
  kWall,
  kWood,
  kFabric,
  kMetal,
  // Outdoor (terrain scene). kTerrain reads its texture position as (x, y, signed distance to the
  // road centre): asphalt with edge lines, a gravel shoulder, then grass. kFacade reads (along the
  // wall, height, wall id).
  kTerrain,
  kFacade,
  kRoof,
  kBark,
  kLeaves,
  kCarPaint,
  kGlass
};

// Shape of one person. Lengths scale with height; the rest pose stands at the origin, feet on z =
// 0, facing -y, z up, left side at +x.
struct BodyParams {
  double height_m = 1.75;  // 1.6 - 1.9 is the range the studio is meant for
  double girth = 1.0;      // scales widths and radii (0.85 slim - 1.2 broad)
  double voxel_m =
      0.01;  // grid step of the rest-pose meshing (surface nets); 0.01 gives ~20k vertices
  double blend_m = 0.025;  // smooth-union radius between parts (no visible seams)
  std::uint8_t shirt_style =
      0;  // 0 striped, 1 checked: varies the procedural texture between people
};

// The rest-pose mesh and its skin binding.
struct BodyModel {
  BodyParams params;
  TriangleMesh rest;  // positions, normals, colours (albedo at each vertex)
  std::vector<std::array<std::uint8_t, 4>> bones;  // per vertex, up to four bones
  std::vector<std::array<float, 4>> weights;       // per vertex, summing to 1
  std::vector<Material> materials;                 // per vertex
  std::array<Eigen::Vector3f, kNumBones> joints;   // rest position of each bone's pivot
  std::array<int, kNumBones> parents;              // -1 for the pelvis
};

// Meshes the body (smooth union of tapered capsules and ellipsoids, Quilez's polynomial smooth
// minimum) with surface nets (Gibson 1998) and binds each vertex to the bones of the parts nearest
// to it.
Expected<BodyModel> BuildBody(const BodyParams& params, const Parallel& pool);

// Motions of the studio person.
enum class Motion : std::uint8_t { kIdle, kWave, kTurn, kWalk, kTalk };
// "idle", "wave", "turn", "walk", "talk"; kInvalidArgument naming the choices otherwise.
Expected<Motion> ParseMotion(std::string_view name);
std::string_view MotionName(Motion m);

// The skinning transform of every bone: maps rest-pose coordinates to world coordinates.
using Pose = std::array<Transform3f, kNumBones>;

// The pose at time t (seconds) of a person whose rest frame is placed in the world by
// T_world_person. idle: sway and breathing; wave: right arm up, forearm waving at 1.5 Hz; turn: a
// full turn about the vertical in 10 s; walk: a circle of 0.6 m radius at 0.6 m/s with leg and arm
// swing; talk: head nods and hand gestures. `phase` (seconds) shifts the motion so that two people
// do not move in lockstep.
Pose ComputePose(const BodyModel& body, Motion motion, double t_s,
                 const Transform3d& T_world_person, double phase_s = 0.0);

// Linear blend skinning: out.positions/normals = the posed body (allocations reused).
// `out.triangles` and `out.colors` are copied from the rest mesh the first time only (they do not
// change).
void SkinBody(const BodyModel& body, const Pose& pose, const Parallel& pool, TriangleMesh& out);

// The procedural albedo of a material at a rest-pose (or, for static geometry, world) position:
// stripes, checks, weave, planks and 2 mm grain, so that texture errors can be measured. `style`
// varies the shirt.
Eigen::Vector3f Albedo(Material material, const Eigen::Vector3f& p, std::uint8_t style);

// The mean luminance of a material's albedo (what time-of-flight dropouts on dark surfaces depend
// on).
float MaterialLuminance(Material material);

}  // namespace telemesh::sim
