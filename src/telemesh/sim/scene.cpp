#include "telemesh/sim/scene.hpp"

#include <algorithm>
#include <cmath>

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
}

void SceneGeometry::AddQuad(const Vector3f& p0, const Vector3f& p1, const Vector3f& p2, const Vector3f& p3,
                            Material material, std::uint8_t label) {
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

void SceneGeometry::AddTiledQuad(const Vector3f& p0, const Vector3f& p1, const Vector3f& p2, const Vector3f& p3,
                                 Material material, float tile_m) {
  const int nu = std::max(1, static_cast<int>(std::ceil((p1 - p0).norm() / tile_m)));
  const int nv = std::max(1, static_cast<int>(std::ceil((p3 - p0).norm() / tile_m)));
  // Bilinear in the quad's corners (exact for the planar parallelograms used here).
  const auto at = [&](int i, int j) {
    const float u = static_cast<float>(i) / static_cast<float>(nu), v = static_cast<float>(j) / static_cast<float>(nv);
    return Vector3f((1 - u) * (1 - v) * p0 + u * (1 - v) * p1 + u * v * p2 + (1 - u) * v * p3);
  };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) AddQuad(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1), material);
}

void SceneGeometry::AddBox(const Aabb& box, Material material, bool inward, std::uint8_t label) {
  const Vector3f& a = box.min;
  const Vector3f& b = box.max;
  // Corners c[xyz bits].
  Vector3f c[8];
  for (int i = 0; i < 8; ++i) c[i] = Vector3f(i & 1 ? b.x() : a.x(), i & 2 ? b.y() : a.y(), i & 4 ? b.z() : a.z());
  // Faces counter-clockwise seen from outside.
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) {
    if (inward) {
      AddQuad(c[f[3]], c[f[2]], c[f[1]], c[f[0]], material, label);
    } else {
      AddQuad(c[f[0]], c[f[1]], c[f[2]], c[f[3]], material, label);
    }
  }
}

namespace {

Aabb Box(float x0, float y0, float z0, float x1, float y1, float z1) {
  Aabb b;
  b.Extend(Vector3f(x0, y0, z0));
  b.Extend(Vector3f(x1, y1, z1));
  return b;
}

}  // namespace

void AddStudioRoom(SceneGeometry& g) {
  // Room: walls and ceiling seen from inside; the floor gets its own material.
  const float h = 3.5f, top = 2.8f;
  const float tile = 0.5f;
  g.AddTiledQuad({-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}, Material::kFloor, tile);
  g.AddTiledQuad({-h, -h, top}, {-h, h, top}, {h, h, top}, {h, -h, top}, Material::kWall, tile);
  g.AddTiledQuad({-h, -h, 0}, {-h, -h, top}, {h, -h, top}, {h, -h, 0}, Material::kWall, tile);  // y = -h
  g.AddTiledQuad({h, h, 0}, {h, h, top}, {-h, h, top}, {-h, h, 0}, Material::kWall, tile);      // y = +h
  g.AddTiledQuad({-h, h, 0}, {-h, h, top}, {-h, -h, top}, {-h, -h, 0}, Material::kWall, tile);  // x = -h
  g.AddTiledQuad({h, -h, 0}, {h, -h, top}, {h, h, top}, {h, h, 0}, Material::kWall, tile);      // x = +h
  // Clutter, kept out of the 1.2 m circle where people move and out of the 2.1 m camera stands' sight lines' centre.
  // Table with four legs behind-left of the subject.
  g.AddBox(Box(1.6f, 1.2f, 0.72f, 2.8f, 2.0f, 0.76f), Material::kWood);
  for (float x : {1.65f, 2.71f})
    for (float y : {1.25f, 1.91f}) g.AddBox(Box(x, y, 0.0f, x + 0.05f, y + 0.05f, 0.72f), Material::kWood);
  g.AddBox(Box(-3.4f, 0.8f, 0.0f, -2.9f, 2.2f, 1.9f), Material::kWood);       // tall cabinet
  g.AddBox(Box(-2.6f, -3.4f, 0.0f, -0.6f, -2.55f, 0.45f), Material::kFabric);  // sofa seat
  g.AddBox(Box(-2.6f, -3.4f, 0.45f, -0.6f, -3.1f, 0.9f), Material::kFabric);   // sofa back
  g.AddBox(Box(1.0f, 3.1f, 0.0f, 2.6f, 3.45f, 1.2f), Material::kWood);         // low shelf
  g.AddBox(Box(2.9f, -2.9f, 0.0f, 2.95f, -2.85f, 1.6f), Material::kMetal);     // floor lamp
  g.AddBox(Box(2.75f, -3.05f, 1.6f, 3.1f, -2.7f, 1.85f), Material::kFabric);   // its shade
  g.AddBox(Box(-1.9f, 2.3f, 0.0f, -1.3f, 2.9f, 0.45f), Material::kWood);       // a crate
}

void SceneToMesh(const SceneGeometry& g, TriangleMesh& out) {
  out.Clear();
  out.positions = g.positions;
  out.normals = g.normals;
  out.triangles = g.triangles;
  out.colors.assign(g.positions.size(), Rgb8{128, 128, 128});
  for (std::size_t t = 0; t < g.triangles.size(); ++t) {
    for (const std::uint32_t v : g.triangles[t]) {
      const Vector3f c = Albedo(g.materials[t], g.texture[v], g.styles[t]).cwiseMax(0.0f).cwiseMin(1.0f) * 255.0f;
      out.colors[v] = {static_cast<std::uint8_t>(c.x() + 0.5f), static_cast<std::uint8_t>(c.y() + 0.5f),
                       static_cast<std::uint8_t>(c.z() + 0.5f)};
    }
  }
}

Expected<StudioScene> BuildStudioScene(const StudioSceneConfig& config, const Parallel& pool) {
  if (config.people < 1 || config.people > 2) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("people: {} is not 1 or 2", config.people));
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
  return scene;
}

void PoseStudio(StudioScene& scene, double t_s, const Parallel& pool) {
  if (scene.posed_t_s == t_s) return;
  for (Person& person : scene.people) {
    const Pose pose = ComputePose(person.body, person.motion, t_s, person.T_world_person, person.phase_s);
    SkinBody(person.body, pose, pool, person.posed);
    std::copy(person.posed.positions.begin(), person.posed.positions.end(),
              scene.geometry.positions.begin() + static_cast<std::ptrdiff_t>(person.first_vertex));
    std::copy(person.posed.normals.begin(), person.posed.normals.end(),
              scene.geometry.normals.begin() + static_cast<std::ptrdiff_t>(person.first_vertex));
  }
  scene.posed_t_s = t_s;
}

}  // namespace telemesh::sim
