// The `terrain` scene: outdoor ground for robots. A closed road loop over smooth hills (a
// heightfield mesh), with buildings, trees and parked cars beside it. Every triangle carries a
// class label (TerrainClass) in SceneGeometry::labels and a procedural material. Deterministic from
// the seed.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/sim/scene.hpp"

namespace telemesh::sim {

// Per-triangle (and per Lidar point) class. 0 is "no return / unlabelled".
enum class TerrainClass : std::uint8_t {
  kUnlabelled = 0,
  kGround = 1,
  kBuilding = 2,
  kVegetation = 3,
  kVehicle = 4
};
// "unlabelled", "ground", "building", "vegetation", "vehicle"; "unknown" for other values.
std::string_view TerrainClassName(std::uint8_t label);

struct TerrainConfig {
  std::uint64_t seed = 1;
  float size_m = 300.0f;  // the ground is a square of this side centred on the origin
  float cell_m = 1.5f;    // heightfield grid step
  float hill_amplitude_m = 6.0f;
  float road_width_m = 7.0f;  // two 3.5 m lanes
  int buildings = 36;
  int trees = 220;
  int parked_cars = 16;
};

struct TerrainScene {
  TerrainConfig config;
  SceneGeometry geometry;  // labels: TerrainClass; all static (static_triangles = all)
  double road_length_m = 0;

  // Natural ground height at (x, y) before the road is levelled into it (a sum of four seeded
  // sinusoids).
  double Hills(double x, double y) const;
  // The road centre line as a smooth closed curve of the parameter u in [0, 2 pi): x, y and the
  // road surface height.
  Eigen::Vector3d RoadCentre(double u) const;
  // The curve parameter u at arc length s along the centre line (periodic in road_length_m): a
  // Fourier series fitted to the exact arc length, smooth in s, so that a path driven at ds/dt = v
  // has speed v (to ~1e-4).
  double RoadParameter(double s_m) const;
  // Ground height of the mesh at (x, y) (the triangle under the point), NaN outside the square.
  double GroundHeight(double x, double y) const;
  // Signed horizontal distance from (x, y) to the road centre line (positive on the left of
  // increasing u) and the curve parameter of the nearest centre point.
  double RoadDistance(double x, double y, double* u_nearest = nullptr) const;

  // Internal: seeded shape parameters.
  double hill_k[4][2] = {}, hill_phase[4] = {}, hill_amp[4] = {};
  double road_phase[2] = {};
  int grid_n = 0;                            // cells per side
  std::vector<Eigen::Vector2d> centre_line;  // dense polyline of the centre (for distances)
  std::vector<double> centre_u;
  std::vector<double> arc_cos,
      arc_sin;  // Fourier coefficients of u(s) - 2 pi s / L, harmonics 0..n-1
};

Expected<TerrainScene> BuildTerrain(const TerrainConfig& config, const Parallel& pool);

// Binary little-endian PLY of the scene with per-vertex colour (albedo) and per-vertex and per-face
// `label` (every vertex belongs to triangles of one class). `telemesh info` and io::ReadPly read it
// (the vertex labels).
Status WriteLabelledPly(const std::filesystem::path& path, const SceneGeometry& g);

}  // namespace telemesh::sim
