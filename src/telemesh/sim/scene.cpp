#include "telemesh/sim/scene.hpp"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include <fmt/format.h>

namespace telemesh::sim {

using Eigen::Vector3f;

void SceneGeometry::Clear() {
  positions.clear();
  normals.clear();
  texture.clear();
  triangles.clear();
  labels.clear();
  materials.clear();
  styles.clear();
  static_triangles = 0;
  chunks.clear();
  cells.clear();
  portals.clear();
}

void SceneGeometry::CloseChunk(std::uint32_t cell) {
  SceneChunk c;
  c.cell = cell;
  if (!chunks.empty()) {
    c.first_triangle = chunks.back().first_triangle + chunks.back().triangle_count;
    c.first_vertex = chunks.back().first_vertex + chunks.back().vertex_count;
  }
  c.triangle_count = static_cast<std::uint32_t>(triangles.size()) - c.first_triangle;
  c.vertex_count = static_cast<std::uint32_t>(positions.size()) - c.first_vertex;
  if (c.triangle_count == 0) return;
  for (std::uint32_t v = c.first_vertex; v < c.first_vertex + c.vertex_count; ++v)
    c.bounds.Extend(positions[v]);
  chunks.push_back(c);
}

void SceneGeometry::AddQuad(const Vector3f& p0, const Vector3f& p1, const Vector3f& p2,
                            const Vector3f& p3, Material material, std::uint8_t label) {
  const auto base = static_cast<std::uint32_t>(positions.size());
  const Vector3f n = (p1 - p0).cross(p2 - p0).normalized();
  for (const Vector3f& p : {p0, p1, p2, p3}) {
    positions.push_back(p);
    normals.push_back(n);
    texture.push_back(p);
  }
  triangles.push_back({base, base + 1, base + 2});
  triangles.push_back({base, base + 2, base + 3});
  for (int i = 0; i < 2; ++i) {
    labels.push_back(label);
    materials.push_back(material);
    styles.push_back(0);
  }
}

void SceneGeometry::AddTiledQuad(const Vector3f& p0, const Vector3f& p1, const Vector3f& p2,
                                 const Vector3f& p3, Material material, float tile_m) {
  const int nu = std::max(1, static_cast<int>(std::ceil((p1 - p0).norm() / tile_m)));
  const int nv = std::max(1, static_cast<int>(std::ceil((p3 - p0).norm() / tile_m)));
  // Bilinear in the quad's corners (exact for the planar parallelograms used here).
  const auto at = [&](int i, int j) {
    const float u = static_cast<float>(i) / static_cast<float>(nu),
                v = static_cast<float>(j) / static_cast<float>(nv);
    return Vector3f((1 - u) * (1 - v) * p0 + u * (1 - v) * p1 + u * v * p2 + (1 - u) * v * p3);
  };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i)
      AddQuad(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1), material);
}

void SceneGeometry::AddBox(const Aabb& box, Material material, bool inward, std::uint8_t label) {
  const Vector3f& a = box.min;
  const Vector3f& b = box.max;
  // Corners c[xyz bits].
  Vector3f c[8];
  for (int i = 0; i < 8; ++i)
    c[i] = Vector3f(i & 1 ? b.x() : a.x(), i & 2 ? b.y() : a.y(), i & 4 ? b.z() : a.z());
  // Faces counter-clockwise seen from outside.
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) {
    if (inward) {
      AddQuad(c[f[3]], c[f[2]], c[f[1]], c[f[0]], material, label);
    } else {
      AddQuad(c[f[0]], c[f[1]], c[f[2]], c[f[3]], material, label);
    }
  }
}

namespace {

// A geodesic sphere: the icosahedron subdivided four times (5120 triangles; edges of 0.06 radius),
// appended as the scene's calibration ball with label none and a matte white paint.
void AddBall(double radius_m, StudioScene& scene) {
  const float g = (1.0f + std::sqrt(5.0f)) / 2.0f;
  std::vector<Vector3f> v = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0},
                             {0, -1, g}, {0, 1, g}, {0, -1, -g}, {0, 1, -g},
                             {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  std::vector<Triangle> t = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                             {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                             {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                             {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (Vector3f& p : v) p.normalize();
  for (int level = 0; level < 4; ++level) {
    std::unordered_map<std::uint64_t, std::uint32_t> midpoint;
    const auto mid = [&](std::uint32_t a, std::uint32_t b) {
      const std::uint64_t key = (std::uint64_t{std::min(a, b)} << 32) | std::max(a, b);
      const auto [it, inserted] = midpoint.try_emplace(key, static_cast<std::uint32_t>(v.size()));
      if (inserted) v.push_back((v[a] + v[b]).normalized());
      return it->second;
    };
    std::vector<Triangle> finer;
    finer.reserve(t.size() * 4);
    for (const Triangle& f : t) {
      const std::uint32_t ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
      finer.push_back({f[0], ab, ca});
      finer.push_back({f[1], bc, ab});
      finer.push_back({f[2], ca, bc});
      finer.push_back({ab, bc, ca});
    }
    t = std::move(finer);
  }
  SceneGeometry& geo = scene.geometry;
  scene.ball.radius_m = radius_m;
  scene.ball.first_vertex = geo.positions.size();
  scene.ball.directions = v;
  const auto base = static_cast<std::uint32_t>(scene.ball.first_vertex);
  const auto r = static_cast<float>(radius_m);
  for (const Vector3f& d : v) {
    geo.positions.push_back(r * d);  // placed by PoseStudio
    geo.normals.push_back(d);
    geo.texture.push_back(r * d);
  }
  for (const Triangle& f : t) {
    geo.triangles.push_back({f[0] + base, f[1] + base, f[2] + base});
    geo.labels.push_back(kBodyIndexNone);
    geo.materials.push_back(Material::kWall);
    geo.styles.push_back(0);
  }
}

Aabb Box(float x0, float y0, float z0, float x1, float y1, float z1) {
  Aabb b;
  b.Extend(Vector3f(x0, y0, z0));
  b.Extend(Vector3f(x1, y1, z1));
  return b;
}

struct StudioBox {
  float x0, y0, z0, x1, y1, z1;
  Material material;
  Aabb box() const { return Box(x0, y0, z0, x1, y1, z1); }
};
// The studio room's furniture, in drawing order: a table with four legs behind-left of the
// subject, a tall cabinet, a sofa (seat, back), a low shelf, a floor lamp (stand, shade), a crate.
constexpr StudioBox kStudioFurniture[] = {
    {1.6f, 1.2f, 0.72f, 2.8f, 2.0f, 0.76f, Material::kWood},
    {1.65f, 1.25f, 0.0f, 1.65f + 0.05f, 1.25f + 0.05f, 0.72f, Material::kWood},
    {1.65f, 1.91f, 0.0f, 1.65f + 0.05f, 1.91f + 0.05f, 0.72f, Material::kWood},
    {2.71f, 1.25f, 0.0f, 2.71f + 0.05f, 1.25f + 0.05f, 0.72f, Material::kWood},
    {2.71f, 1.91f, 0.0f, 2.71f + 0.05f, 1.91f + 0.05f, 0.72f, Material::kWood},
    {-3.4f, 0.8f, 0.0f, -2.9f, 2.2f, 1.9f, Material::kWood},
    {-2.6f, -3.4f, 0.0f, -0.6f, -2.55f, 0.45f, Material::kFabric},
    {-2.6f, -3.4f, 0.45f, -0.6f, -3.1f, 0.9f, Material::kFabric},
    {1.0f, 3.1f, 0.0f, 2.6f, 3.45f, 1.2f, Material::kWood},
    {2.9f, -2.9f, 0.0f, 2.95f, -2.85f, 1.6f, Material::kMetal},
    {2.75f, -3.05f, 1.6f, 3.1f, -2.7f, 1.85f, Material::kFabric},
    {-1.9f, 2.3f, 0.0f, -1.3f, 2.9f, 0.45f, Material::kWood},
};

}  // namespace

void AddStudioRoom(SceneGeometry& g) {
  // Room: walls and ceiling seen from inside; the floor gets its own material.
  const float h = 3.5f, top = 2.8f;
  const float tile = 0.5f;
  g.AddTiledQuad({-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}, Material::kFloor, tile);
  g.AddTiledQuad({-h, -h, top}, {-h, h, top}, {h, h, top}, {h, -h, top}, Material::kWall, tile);
  g.AddTiledQuad({-h, -h, 0}, {-h, -h, top}, {h, -h, top}, {h, -h, 0}, Material::kWall,
                 tile);  // y = -h
  g.AddTiledQuad({h, h, 0}, {h, h, top}, {-h, h, top}, {-h, h, 0}, Material::kWall,
                 tile);  // y = +h
  g.AddTiledQuad({-h, h, 0}, {-h, h, top}, {-h, -h, top}, {-h, -h, 0}, Material::kWall,
                 tile);  // x = -h
  g.AddTiledQuad({h, -h, 0}, {h, -h, top}, {h, h, top}, {h, h, 0}, Material::kWall,
                 tile);  // x = +h
  // Clutter, kept out of the 1.2 m circle where people move and out of the 2.1 m camera stands'
  // sight lines' centre (the pieces of kStudioFurniture, in these exact coordinates).
  for (const StudioBox& b : kStudioFurniture) g.AddBox(b.box(), b.material);
}

namespace {

// Each piece's boxes in kStudioFurniture (first, count), and which way its back faces in the
// studio.
constexpr int kPieceBoxes[kFurnitureKinds][2] = {{0, 5}, {5, 1}, {6, 2}, {8, 1}, {9, 2}, {11, 1}};
const Eigen::Vector2f kPieceBack[kFurnitureKinds] = {{0, 1}, {-1, 0}, {0, -1},
                                                     {0, 1}, {1, 0},  {0, 1}};

// Rotates (x, y) by quarter turns counter-clockwise.
Eigen::Vector2f QuarterTurns(const Eigen::Vector2f& p, int k) {
  switch (((k % 4) + 4) % 4) {
    case 1:
      return {-p.y(), p.x()};
    case 2:
      return {-p.x(), -p.y()};
    case 3:
      return {p.y(), -p.x()};
    default:
      return p;
  }
}
// The quarter turns that take the unit axis `from` to `to`.
int TurnsBetween(const Eigen::Vector2f& from, const Eigen::Vector2f& to) {
  for (int k = 0; k < 4; ++k)
    if ((QuarterTurns(from, k) - to).norm() < 1e-3f) return k;
  return 0;
}

// The piece's boxes turned so that its back faces `back`, its footprint starting at the origin.
std::vector<std::pair<Aabb, Material>> PieceBoxes(Furniture kind, const Eigen::Vector2f& back) {
  const auto k = static_cast<std::size_t>(kind);
  const int turns = TurnsBetween(kPieceBack[k], back);
  std::vector<std::pair<Aabb, Material>> out;
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(1e9f);
  for (int i = kPieceBoxes[k][0]; i < kPieceBoxes[k][0] + kPieceBoxes[k][1]; ++i) {
    const Aabb b = kStudioFurniture[static_cast<std::size_t>(i)].box();
    Aabb r;
    for (const Vector3f& c : {b.min, b.max}) {
      const Eigen::Vector2f q = QuarterTurns(c.head<2>(), turns);
      r.Extend(Vector3f(q.x(), q.y(), c.z()));
    }
    lo = lo.cwiseMin(r.min.head<2>());
    out.emplace_back(r, kStudioFurniture[static_cast<std::size_t>(i)].material);
  }
  for (auto& [box, material] : out) {
    box.min.head<2>() -= lo;
    box.max.head<2>() -= lo;
  }
  return out;
}

}  // namespace

Eigen::Vector2f FurnitureFootprint(Furniture kind) {
  Aabb all;
  for (const auto& [box, material] : PieceBoxes(kind, {0, 1})) all.Extend(box);
  return {all.max.x(), all.max.y()};
}

void AddFurniture(SceneGeometry& g, Furniture kind, const Eigen::Vector2f& corner,
                  const Eigen::Vector2f& back, std::uint32_t cell) {
  for (const auto& [box, material] : PieceBoxes(kind, back)) {
    const Vector3f off(corner.x(), corner.y(), 0.0f);
    Aabb b;
    b.Extend(box.min + off);
    b.Extend(box.max + off);
    g.AddBox(b, material);
  }
  g.CloseChunk(cell);
}

void SceneToMesh(const SceneGeometry& g, TriangleMesh& out) {
  out.Clear();
  out.positions = g.positions;
  out.normals = g.normals;
  out.triangles = g.triangles;
  out.colors.assign(g.positions.size(), Rgb8{128, 128, 128});
  for (std::size_t t = 0; t < g.triangles.size(); ++t) {
    for (const std::uint32_t v : g.triangles[t]) {
      const Vector3f c =
          Albedo(g.materials[t], g.texture[v], g.styles[t]).cwiseMax(0.0f).cwiseMin(1.0f) * 255.0f;
      out.colors[v] = {static_cast<std::uint8_t>(c.x() + 0.5f),
                       static_cast<std::uint8_t>(c.y() + 0.5f),
                       static_cast<std::uint8_t>(c.z() + 0.5f)};
    }
  }
}

Expected<StudioScene> BuildStudioScene(const StudioSceneConfig& config, const Parallel& pool) {
  if (config.people < 0 || config.people > 2) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("people: {} is not 0, 1 or 2", config.people));
  }
  if (!(config.ball_radius_m >= 0 && config.ball_radius_m <= 0.5)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("ball radius: {} m is outside [0, 0.5]", config.ball_radius_m));
  }
  StudioScene scene;
  if (config.room) AddStudioRoom(scene.geometry);
  scene.geometry.static_triangles = scene.geometry.triangles.size();
  for (int p = 0; p < config.people; ++p) {
    BodyParams bp;
    bp.height_m = p == 0 ? config.height_m : config.height_m - 0.1;
    bp.girth = p == 0 ? 1.0 : 0.92;
    bp.voxel_m = config.body_voxel_m;
    bp.shirt_style = static_cast<std::uint8_t>(p);
    TELEMESH_ASSIGN_OR_RETURN(BodyModel body, BuildBody(bp, pool));
    Person person;
    person.body = std::move(body);
    person.motion = config.motion;
    person.T_world_person = p == 0 ? Transform3d::Identity()
                                   : Transform3d::FromAxisAngle(Eigen::Vector3d::UnitZ(), 0.3,
                                                                Eigen::Vector3d(1.3, -0.2, 0.0));
    person.phase_s = 2.7 * p;
    SceneGeometry& g = scene.geometry;
    person.first_vertex = g.positions.size();
    const auto base = static_cast<std::uint32_t>(person.first_vertex);
    const TriangleMesh& rest = person.body.rest;
    g.positions.insert(g.positions.end(), rest.positions.begin(), rest.positions.end());
    g.normals.insert(g.normals.end(), rest.normals.begin(), rest.normals.end());
    g.texture.insert(g.texture.end(), rest.positions.begin(), rest.positions.end());
    for (const Triangle& t : rest.triangles) {
      g.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
      g.labels.push_back(static_cast<std::uint8_t>(p));
      g.materials.push_back(person.body.materials[t[0]]);
      g.styles.push_back(bp.shirt_style);
    }
    scene.people.push_back(std::move(person));
  }
  if (config.ball_radius_m > 0) AddBall(config.ball_radius_m, scene);
  return scene;
}

Eigen::Vector3d BallCentre(const StudioScene& scene, double t_s) {
  constexpr double kTwoPi = 2.0 * 3.14159265358979323846;
  const Eigen::Vector3d subject = scene.subject.cast<double>();
  return subject + Eigen::Vector3d(0.5 * std::sin(kTwoPi * 0.29 * t_s),
                                   0.3 * std::sin(kTwoPi * 0.37 * t_s + 1.0),
                                   1.1 + 0.4 * std::sin(kTwoPi * 0.23 * t_s + 2.0));
}

void PoseStudio(StudioScene& scene, double t_s, const Parallel& pool) {
  if (scene.posed_t_s == t_s) return;
  for (Person& person : scene.people) {
    const Pose pose =
        ComputePose(person.body, person.motion, t_s, person.T_world_person, person.phase_s);
    SkinBody(person.body, pose, pool, person.posed);
    std::copy(person.posed.positions.begin(), person.posed.positions.end(),
              scene.geometry.positions.begin() + static_cast<std::ptrdiff_t>(person.first_vertex));
    std::copy(person.posed.normals.begin(), person.posed.normals.end(),
              scene.geometry.normals.begin() + static_cast<std::ptrdiff_t>(person.first_vertex));
  }
  if (scene.ball.radius_m > 0) {
    const Vector3f c = BallCentre(scene, t_s).cast<float>();
    const auto r = static_cast<float>(scene.ball.radius_m);
    for (std::size_t i = 0; i < scene.ball.directions.size(); ++i) {
      scene.geometry.positions[scene.ball.first_vertex + i] = c + r * scene.ball.directions[i];
    }
  }
  scene.posed_t_s = t_s;
}

}  // namespace telemesh::sim
