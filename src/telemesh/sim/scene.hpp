// Scene geometry of the virtual studio: one flat soup of triangles in world coordinates (room
// first, then people), with what the renderer needs per vertex (normal, texture position) and per
// triangle (label, material).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/sim/body.hpp"

namespace telemesh::sim {

// A part of a scene (a wall, a piece of furniture) that renderers may skip as a whole when its
// bounds lie outside the view: triangles [first_triangle, +triangle_count) use only vertices
// [first_vertex, +vertex_count).
struct SceneChunk {
  std::uint32_t first_triangle = 0, triangle_count = 0;
  std::uint32_t first_vertex = 0, vertex_count = 0;
  Aabb bounds;
  std::uint32_t cell = 0;  // index into SceneGeometry::cells, when the scene has cells
};

// An opening between two cells (a doorway): the box spanning it through the wall's thickness.
struct ScenePortal {
  std::uint32_t a = 0, b = 0;
  Aabb opening;
};

struct SceneGeometry {
  std::vector<Eigen::Vector3f> positions;  // world, this instant
  std::vector<Eigen::Vector3f>
      normals;  // world, unit, per vertex (smooth on people, flat on the room)
  std::vector<Eigen::Vector3f>
      texture;  // where the procedural texture is evaluated: rest pose / world
  std::vector<Triangle>
      triangles;  // counter-clockwise seen from the side that is drawn (back faces culled)
  std::vector<std::uint8_t> labels;  // per triangle: person id 0-5, or kBodyIndexNone
  std::vector<Material> materials;   // per triangle
  std::vector<std::uint8_t> styles;  // per triangle: texture variant
  // The first `static_triangles` triangles never move or change (the room): renderers whose camera
  // stays put cache their shading between frames.
  std::size_t static_triangles = 0;
  // Empty: draw every triangle. Otherwise the chunks cover every triangle, in order, and the
  // renderer culls those outside the camera's view (CloseChunk builds them).
  std::vector<SceneChunk> chunks;
  // Cells and portals (Luebke & Georges 1995), optional: closed boxes of space (rooms) whose
  // chunks can be seen from another cell only through chains of portals. A camera inside a cell
  // then draws only the cells whose portals it sees, each clipped to the portals' screen bounds.
  std::vector<Aabb> cells;
  std::vector<ScenePortal> portals;

  void Clear();
  // Ends the chunk that holds everything added since the previous chunk (no-op if nothing was),
  // in `cell`.
  void CloseChunk(std::uint32_t cell = 0);
  // Adds a planar quad p0 p1 p2 p3 (counter-clockwise seen from the drawn side) with a flat normal.
  void AddQuad(const Eigen::Vector3f& p0, const Eigen::Vector3f& p1, const Eigen::Vector3f& p2,
               const Eigen::Vector3f& p3, Material material, std::uint8_t label = kBodyIndexNone);
  // Adds the quad as a grid of tiles no larger than `tile_m` (large triangles cost the rasterizer
  // their bounding box).
  void AddTiledQuad(const Eigen::Vector3f& p0, const Eigen::Vector3f& p1, const Eigen::Vector3f& p2,
                    const Eigen::Vector3f& p3, Material material, float tile_m);
  // Adds the six faces of `box`, drawn from outside (inward = false) or from inside (a room).
  void AddBox(const Aabb& box, Material material, bool inward = false,
              std::uint8_t label = kBodyIndexNone);
};

// What the studio contains.
struct StudioSceneConfig {
  int people = 1;                 // 0 (an empty studio), 1 or 2
  Motion motion = Motion::kWave;  // every person's motion (the second is phase-shifted)
  double height_m = 1.75;         // first person; the second is 0.1 m shorter
  double body_voxel_m = 0.01;     // rest-pose meshing step
  bool room = true;               // floor, walls and furniture as background clutter
  // > 0: a calibration ball of this radius is carried through the capture volume (its carrier is
  // not drawn), for `telemesh calibrate --target ball`. 0: none.
  double ball_radius_m = 0.0;
};

struct Person {
  BodyModel body;
  Motion motion = Motion::kIdle;
  Transform3d T_world_person;  // where the rest frame stands
  double phase_s = 0;
  TriangleMesh posed;  // the exact surface at the last PoseStudio time (world coordinates)
  std::size_t first_vertex = 0;
};

// The calibration ball: a sphere (geodesic, smooth normals, matte white) whose centre follows
// BallCentre(t). `directions` are its vertices on the unit sphere.
struct CalibrationBall {
  double radius_m = 0.0;  // 0: no ball
  std::size_t first_vertex = 0;
  std::vector<Eigen::Vector3f> directions;
};

struct StudioScene {
  SceneGeometry geometry;
  std::vector<Person> people;
  CalibrationBall ball;
  Eigen::Vector3f subject{0.0f, 0.0f,
                          0.0f};  // floor point the rigs aim at (the first person's stand)
  double posed_t_s = -1.0;
};

// A 7 m x 7 m x 2.8 m room (planked floor, painted walls, a table, a cabinet, a sofa, a shelf and a
// lamp) around the subject standing at the origin, and the people. The second person stands 1.3 m
// to the subject's left, 0.2 m in front, turned by 17 degrees (clear of every preset camera and of
// the first person's walking circle).
Expected<StudioScene> BuildStudioScene(const StudioSceneConfig& config, const Parallel& pool);

// Centre of the calibration ball at time t (seconds): a Lissajous path through the volume every
// preset rig sees (x +-0.5 m, y +-0.3 m about the subject, 0.7 to 1.5 m above the floor;
// incommensurate 0.29, 0.37, 0.23 Hz, at most 0.9 m/s), so a few seconds of frames spread the
// ball's positions over the whole volume.
Eigen::Vector3d BallCentre(const StudioScene& scene, double t_s);

// Adds the studio's furnished room (all of it static) to `g`.
void AddStudioRoom(SceneGeometry& g);

// The studio room's furniture, piece by piece, for other rooms to reuse.
enum class Furniture : std::uint8_t { kTable, kCabinet, kSofa, kShelf, kLamp, kCrate };
inline constexpr int kFurnitureKinds = 6;
// The footprint of a piece standing with its back to a wall: width along the wall, depth from it.
Eigen::Vector2f FurnitureFootprint(Furniture kind);
// Adds the piece standing on the floor z = 0 with the minimum corner of its footprint at `corner`
// (world x, y), its back turned to `back`: the unit axis direction (+-x or +-y) of the wall behind
// it. Each piece closes its own chunk, in `cell`.
void AddFurniture(SceneGeometry& g, Furniture kind, const Eigen::Vector2f& corner,
                  const Eigen::Vector2f& back, std::uint32_t cell = 0);

// The scene as a plain mesh with per-vertex albedo colours, for ground truth (PLY).
void SceneToMesh(const SceneGeometry& g, TriangleMesh& out);

// Poses every person at time t (seconds) and updates their vertices in the geometry. A no-op if
// already there.
void PoseStudio(StudioScene& scene, double t_s, const Parallel& pool);

}  // namespace telemesh::sim
