#include "telemesh/sim/terrain.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"
#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;
using Eigen::Vector3f;

constexpr double kTerrainTwoPi = 2.0 * std::numbers::pi;
constexpr int kCentreSamples = 1536;

// A seeded stream of uniforms: draw i of stream s is a pure function of (seed, s, i).
class Draws {
 public:
  Draws(std::uint64_t seed, std::uint32_t stream) : key_(StreamKey(seed, -7, 0xA11u, stream)) {}
  double Uniform(double lo, double hi) {
    const double u =
        static_cast<double>(Mix64(key_ ^ (n_++ * 0x9E3779B97F4A7C15ull)) >> 11) * 0x1.0p-53;
    return lo + (hi - lo) * u;
  }

 private:
  std::uint64_t key_;
  std::uint64_t n_ = 0;
};

double SmoothStep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

Vector3f F(const Vector3d& v) { return v.cast<float>(); }

struct Footprint {
  Vector2d c;
  double radius;
};

// An oriented box standing on the ground: centre (x, y) of its footprint, half extents along its
// axes, yaw, base and top heights. Walls get facade texture coordinates (along the wall, height
// above the base, wall index).
void AddOrientedBox(SceneGeometry& g, const Vector2d& c, double hx, double hy, double yaw,
                    double z0, double z1, Material wall, Material top, std::uint8_t label,
                    std::uint8_t style, bool facade_uv) {
  const Vector2d ax(std::cos(yaw), std::sin(yaw)), ay(-std::sin(yaw), std::cos(yaw));
  Vector2d corner[4] = {c - hx * ax - hy * ay, c + hx * ax - hy * ay, c + hx * ax + hy * ay,
                        c - hx * ax + hy * ay};
  const auto add_quad = [&](const Vector3d& p0, const Vector3d& p1, const Vector3d& p2,
                            const Vector3d& p3, Material m, const Vector3f* uv) {
    const auto base = static_cast<std::uint32_t>(g.positions.size());
    const Vector3f n = F((p1 - p0).cross(p2 - p0).normalized());
    const Vector3d ps[4] = {p0, p1, p2, p3};
    for (int i = 0; i < 4; ++i) {
      g.positions.push_back(F(ps[i]));
      g.normals.push_back(n);
      g.texture.push_back(uv != nullptr ? uv[i] : F(ps[i]));
    }
    g.triangles.push_back({base, base + 1, base + 2});
    g.triangles.push_back({base, base + 2, base + 3});
    for (int i = 0; i < 2; ++i) {
      g.labels.push_back(label);
      g.materials.push_back(m);
      g.styles.push_back(style);
    }
  };
  for (int k = 0; k < 4; ++k) {
    const Vector2d& a = corner[k];
    const Vector2d& b = corner[(k + 1) % 4];
    const auto len = static_cast<float>((b - a).norm());
    const auto h = static_cast<float>(z1 - z0);
    const auto w = static_cast<float>(k);
    const Vector3f uv[4] = {{0, 0, w}, {len, 0, w}, {len, h, w}, {0, h, w}};
    add_quad({a.x(), a.y(), z0}, {b.x(), b.y(), z0}, {b.x(), b.y(), z1}, {a.x(), a.y(), z1}, wall,
             facade_uv ? uv : nullptr);
  }
  add_quad({corner[0].x(), corner[0].y(), z1}, {corner[1].x(), corner[1].y(), z1},
           {corner[2].x(), corner[2].y(), z1}, {corner[3].x(), corner[3].y(), z1}, top, nullptr);
}

// Icosphere (subdivided once: 80 triangles) scaled into an ellipsoid, with smooth normals: a tree
// crown.
void AddCrown(SceneGeometry& g, const Vector3d& centre, double rx, double rz, std::uint8_t style) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                             {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                             {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<Triangle> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                             {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                             {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                             {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (Vector3d& p : v) p.normalize();
  std::vector<Triangle> sub;
  for (const Triangle& tri : f) {
    std::uint32_t m[3];
    for (int e = 0; e < 3; ++e) {
      v.push_back(
          (v[tri[static_cast<std::size_t>(e)]] + v[tri[static_cast<std::size_t>((e + 1) % 3)]])
              .normalized());
      m[e] = static_cast<std::uint32_t>(v.size() - 1);
    }
    sub.push_back({tri[0], m[0], m[2]});
    sub.push_back({tri[1], m[1], m[0]});
    sub.push_back({tri[2], m[2], m[1]});
    sub.push_back({m[0], m[1], m[2]});
  }
  const auto base = static_cast<std::uint32_t>(g.positions.size());
  for (const Vector3d& p : v) {
    const Vector3d q = centre + Vector3d(rx * p.x(), rx * p.y(), rz * p.z());
    g.positions.push_back(F(q));
    g.normals.push_back(F(Vector3d(p.x() / rx, p.y() / rx, p.z() / rz).normalized()));
    g.texture.push_back(F(q));
  }
  for (const Triangle& tri : sub) {
    g.triangles.push_back({tri[0] + base, tri[1] + base, tri[2] + base});
    g.labels.push_back(static_cast<std::uint8_t>(TerrainClass::kVegetation));
    g.materials.push_back(Material::kLeaves);
    g.styles.push_back(style);
  }
}

// A hexagonal prism (no caps): a tree trunk.
void AddTrunk(SceneGeometry& g, const Vector3d& foot, double r, double h) {
  const auto base = static_cast<std::uint32_t>(g.positions.size());
  constexpr int kSides = 6;
  for (int i = 0; i < kSides; ++i) {
    const double a = kTerrainTwoPi * i / kSides;
    const Vector3d d(std::cos(a), std::sin(a), 0.0);
    for (int z = 0; z < 2; ++z) {
      const Vector3d p = foot + r * d + Vector3d(0, 0, z * h);
      g.positions.push_back(F(p));
      g.normals.push_back(F(d));
      g.texture.push_back(F(p));
    }
  }
  for (int i = 0; i < kSides; ++i) {
    const auto a0 = base + static_cast<std::uint32_t>(2 * i);
    const auto b0 = base + static_cast<std::uint32_t>(2 * ((i + 1) % kSides));
    g.triangles.push_back({a0, b0, b0 + 1});
    g.triangles.push_back({a0, b0 + 1, a0 + 1});
    for (int k = 0; k < 2; ++k) {
      g.labels.push_back(static_cast<std::uint8_t>(TerrainClass::kVegetation));
      g.materials.push_back(Material::kBark);
      g.styles.push_back(0);
    }
  }
}

}  // namespace

std::string_view TerrainClassName(std::uint8_t label) {
  switch (label) {
    case 0:
      return "unlabelled";
    case 1:
      return "ground";
    case 2:
      return "building";
    case 3:
      return "vegetation";
    case 4:
      return "vehicle";
    default:
      return "unknown";
  }
}

double TerrainScene::Hills(double x, double y) const {
  double h = 0;
  for (int i = 0; i < 4; ++i)
    h += hill_amp[i] * std::sin(hill_k[i][0] * x + hill_k[i][1] * y + hill_phase[i]);
  return h;
}

Vector3d TerrainScene::RoadCentre(double u) const {
  const double r =
      95.0 + 18.0 * std::sin(2.0 * u + road_phase[0]) + 10.0 * std::sin(3.0 * u + road_phase[1]);
  const double x = r * std::cos(u), y = r * std::sin(u);
  return {x, y, Hills(x, y)};
}

double TerrainScene::RoadParameter(double s_m) const {
  const double theta = kTerrainTwoPi * s_m / road_length_m;
  double u = theta + arc_cos[0];
  // cos(k theta), sin(k theta) by the angle-addition recurrence.
  const double c1 = std::cos(theta), s1 = std::sin(theta);
  double ck = c1, sk = s1;
  for (std::size_t k = 1; k < arc_cos.size(); ++k) {
    u += arc_cos[k] * ck + arc_sin[k] * sk;
    const double cn = ck * c1 - sk * s1;
    sk = sk * c1 + ck * s1;
    ck = cn;
  }
  return u;
}

double TerrainScene::RoadDistance(double x, double y, double* u_nearest) const {
  const Vector2d p(x, y);
  double best = std::numeric_limits<double>::infinity(), best_signed = best, best_u = 0;
  const std::size_t n = centre_line.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Vector2d& a = centre_line[i];
    const Vector2d& b = centre_line[(i + 1) % n];
    const Vector2d ab = b - a;
    const double s = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
    const Vector2d q = a + s * ab;
    const double d2 = (p - q).squaredNorm();
    if (d2 < best) {
      best = d2;
      const double cross = ab.x() * (p - a).y() - ab.y() * (p - a).x();
      best_signed = cross >= 0 ? std::sqrt(d2) : -std::sqrt(d2);
      const double u1 = i + 1 < n ? centre_u[i + 1] : kTerrainTwoPi;
      best_u = centre_u[i] + s * (u1 - centre_u[i]);
    }
  }
  if (u_nearest != nullptr) *u_nearest = best_u;
  return best_signed;
}

double TerrainScene::GroundHeight(double x, double y) const {
  const double half = 0.5 * config.size_m, cell = config.cell_m;
  const double gx = (x + half) / cell, gy = (y + half) / cell;
  if (!(gx >= 0 && gy >= 0 && gx <= grid_n && gy <= grid_n))
    return std::numeric_limits<double>::quiet_NaN();
  const int i = std::min(grid_n - 1, static_cast<int>(gx)),
            j = std::min(grid_n - 1, static_cast<int>(gy));
  const double fx = gx - i, fy = gy - j;
  const auto z = [&](int a, int b) {
    return static_cast<double>(
        geometry
            .positions[static_cast<std::size_t>(b) * static_cast<std::size_t>(grid_n + 1) +
                       static_cast<std::size_t>(a)]
            .z());
  };
  // Cells are split along the diagonal (i, j) - (i + 1, j + 1).
  if (fx >= fy)
    return z(i, j) + fx * (z(i + 1, j) - z(i, j)) + fy * (z(i + 1, j + 1) - z(i + 1, j));
  return z(i, j) + fy * (z(i, j + 1) - z(i, j)) + fx * (z(i + 1, j + 1) - z(i, j + 1));
}

Expected<TerrainScene> BuildTerrain(const TerrainConfig& config, const Parallel& pool) {
  if (!(config.size_m >= 280.0f && config.size_m <= 2000.0f)) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("terrain size_m: {} is outside 280-2000 m (the road loop needs 280 m)",
                    config.size_m));
  }
  if (!(config.cell_m >= 0.25f && config.cell_m <= 5.0f)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("terrain cell_m: {} is outside 0.25-5 m", config.cell_m));
  }
  if (config.buildings < 0 || config.trees < 0 || config.parked_cars < 0 ||
      config.buildings > 500 || config.trees > 5000 || config.parked_cars > 500) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("terrain objects: {} buildings, {} trees, {} cars (each 0-500, trees 0-5000)",
                    config.buildings, config.trees, config.parked_cars));
  }
  TerrainScene s;
  s.config = config;
  Draws shape(config.seed, 1);
  for (int i = 0; i < 4; ++i) {
    const double wavelength = shape.Uniform(70.0, 220.0), dir = shape.Uniform(0.0, kTerrainTwoPi);
    s.hill_k[i][0] = kTerrainTwoPi / wavelength * std::cos(dir);
    s.hill_k[i][1] = kTerrainTwoPi / wavelength * std::sin(dir);
    s.hill_phase[i] = shape.Uniform(0.0, kTerrainTwoPi);
    s.hill_amp[i] = config.hill_amplitude_m * (i == 0 ? 0.5 : 0.2) * shape.Uniform(0.7, 1.0);
  }
  s.road_phase[0] = shape.Uniform(0.0, kTerrainTwoPi);
  s.road_phase[1] = shape.Uniform(0.0, kTerrainTwoPi);
  s.centre_line.resize(kCentreSamples);
  s.centre_u.resize(kCentreSamples);
  for (int i = 0; i < kCentreSamples; ++i) {
    const double u = kTerrainTwoPi * i / kCentreSamples;
    s.centre_u[static_cast<std::size_t>(i)] = u;
    s.centre_line[static_cast<std::size_t>(i)] = s.RoadCentre(u).head<2>();
  }

  // Arc length parametrization: exact u(s) on a dense table, then the Fourier series of its
  // periodic part.
  {
    constexpr int kDense = 16384, kUniform = 4096, kHarmonics = 40;
    std::vector<double> arc(kDense + 1, 0.0);
    Vector2d prev = s.RoadCentre(0.0).head<2>();
    for (int i = 1; i <= kDense; ++i) {
      const Vector2d p = s.RoadCentre(kTerrainTwoPi * i / kDense).head<2>();
      arc[static_cast<std::size_t>(i)] = arc[static_cast<std::size_t>(i - 1)] + (p - prev).norm();
      prev = p;
    }
    const double length = arc.back();
    std::vector<double> residual(kUniform);
    for (int j = 0, i = 0; j < kUniform; ++j) {
      const double target = length * j / kUniform;
      while (i + 1 < kDense && arc[static_cast<std::size_t>(i + 1)] < target) ++i;
      const double a0 = arc[static_cast<std::size_t>(i)], a1 = arc[static_cast<std::size_t>(i + 1)];
      const double u = kTerrainTwoPi * (i + (target - a0) / (a1 - a0)) / kDense;
      residual[static_cast<std::size_t>(j)] = u - kTerrainTwoPi * j / kUniform;
    }
    s.arc_cos.assign(kHarmonics, 0.0);
    s.arc_sin.assign(kHarmonics, 0.0);
    for (int k = 0; k < kHarmonics; ++k) {
      double a = 0, b = 0;
      for (int j = 0; j < kUniform; ++j) {
        const double phase = kTerrainTwoPi * k * j / kUniform;
        a += residual[static_cast<std::size_t>(j)] * std::cos(phase);
        b += residual[static_cast<std::size_t>(j)] * std::sin(phase);
      }
      s.arc_cos[static_cast<std::size_t>(k)] = (k == 0 ? 1.0 : 2.0) * a / kUniform;
      s.arc_sin[static_cast<std::size_t>(k)] = (k == 0 ? 0.0 : 2.0) * b / kUniform;
    }
    s.road_length_m = length;
  }

  // Heightfield: natural hills, levelled across the road (flat within 6 m of the centre, blended
  // out by 14 m).
  SceneGeometry& g = s.geometry;
  const int n = static_cast<int>(std::lround(config.size_m / config.cell_m));
  s.grid_n = n;
  const double half = 0.5 * config.size_m, cell = static_cast<double>(config.size_m) / n;
  s.config.cell_m = static_cast<float>(cell);
  const std::size_t nv = static_cast<std::size_t>(n + 1) * static_cast<std::size_t>(n + 1);
  g.positions.resize(nv);
  g.texture.resize(nv);
  g.normals.resize(nv);
  pool.For(0, n + 1, 4, [&](std::int64_t j0, std::int64_t j1) {
    for (auto j = j0; j < j1; ++j) {
      for (int i = 0; i <= n; ++i) {
        const double x = -half + i * cell, y = -half + static_cast<double>(j) * cell;
        double u = 0;
        const double d = s.RoadDistance(x, y, &u);
        const double w = 1.0 - SmoothStep(6.0, 14.0, std::abs(d));
        const double z = (1.0 - w) * s.Hills(x, y) + w * s.RoadCentre(u).z();
        const std::size_t k = static_cast<std::size_t>(j) * static_cast<std::size_t>(n + 1) +
                              static_cast<std::size_t>(i);
        g.positions[k] = F(Vector3d(x, y, z));
        g.texture[k] = F(Vector3d(x, y, d));
      }
    }
  });
  const auto at = [n](int i, int j) {
    return static_cast<std::size_t>(std::clamp(j, 0, n)) * static_cast<std::size_t>(n + 1) +
           static_cast<std::size_t>(std::clamp(i, 0, n));
  };
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const float dzx = g.positions[at(i + 1, j)].z() - g.positions[at(i - 1, j)].z();
      const float dzy = g.positions[at(i, j + 1)].z() - g.positions[at(i, j - 1)].z();
      const float dx = g.positions[at(i + 1, j)].x() - g.positions[at(i - 1, j)].x();
      const float dy = g.positions[at(i, j + 1)].y() - g.positions[at(i, j - 1)].y();
      g.normals[at(i, j)] = Vector3f(-dzx / dx, -dzy / dy, 1.0f).normalized();
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const auto a = static_cast<std::uint32_t>(at(i, j)),
                 b = static_cast<std::uint32_t>(at(i + 1, j));
      const auto c = static_cast<std::uint32_t>(at(i + 1, j + 1)),
                 d = static_cast<std::uint32_t>(at(i, j + 1));
      g.triangles.push_back({a, b, c});
      g.triangles.push_back({a, c, d});
    }
  }
  g.labels.assign(g.triangles.size(), static_cast<std::uint8_t>(TerrainClass::kGround));
  g.materials.assign(g.triangles.size(), Material::kTerrain);
  g.styles.assign(g.triangles.size(), 0);

  // Objects: rejection sampling against the road and each other, from seeded draws (bounded tries).
  std::vector<Footprint> taken;
  const double limit = half - 25.0;
  const auto free_at = [&](const Vector2d& c, double r) {
    for (const Footprint& f : taken)
      if ((f.c - c).norm() < f.radius + r) return false;
    return true;
  };
  const auto ground_min = [&](const Vector2d& c, double r) {
    double z = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 9; ++k) {
      const double a = kTerrainTwoPi * k / 8.0, rr = k == 8 ? 0.0 : r;
      z = std::min(z, s.GroundHeight(c.x() + rr * std::cos(a), c.y() + rr * std::sin(a)));
    }
    return z;
  };
  // Heading of the road near the parameter u (for aligning objects with it).
  const auto road_yaw = [&](double u) {
    const Vector3d d = s.RoadCentre(u + 1e-4) - s.RoadCentre(u - 1e-4);
    return std::atan2(d.y(), d.x());
  };
  Draws place(config.seed, 2);
  for (int b = 0, tries = 0; b < config.buildings && tries < 40 * config.buildings + 40; ++tries) {
    const double u = place.Uniform(0.0, kTerrainTwoPi),
                 side = place.Uniform(0.0, 1.0) < 0.5 ? -1.0 : 1.0;
    const double hx = place.Uniform(5.0, 11.0), hy = place.Uniform(4.0, 8.0),
                 height = place.Uniform(6.0, 24.0);
    const double setback = place.Uniform(16.0, 34.0) + hy;
    const Vector3d c3 = s.RoadCentre(u);
    const double yaw = road_yaw(u);
    const Vector2d normal(-std::sin(yaw), std::cos(yaw));
    const Vector2d c = c3.head<2>() + side * setback * normal;
    const double r = std::hypot(hx, hy);
    if (std::abs(c.x()) > limit || std::abs(c.y()) > limit || !free_at(c, r + 2.0)) continue;
    if (std::abs(s.RoadDistance(c.x(), c.y())) < r + 8.0) continue;
    const double z0 = ground_min(c, r) - 0.5;
    const auto style = static_cast<std::uint8_t>(place.Uniform(0.0, 4.0));
    AddOrientedBox(g, c, hx, hy, yaw, z0, z0 + 0.5 + height, Material::kFacade, Material::kRoof,
                   static_cast<std::uint8_t>(TerrainClass::kBuilding), style, true);
    taken.push_back({c, r});
    ++b;
  }
  for (int k = 0, tries = 0; k < config.parked_cars && tries < 40 * config.parked_cars + 40;
       ++tries) {
    const double u = place.Uniform(0.0, kTerrainTwoPi);
    const double yaw = road_yaw(u);
    const Vector2d normal(-std::sin(yaw), std::cos(yaw));
    const double side = place.Uniform(0.0, 1.0) < 0.5 ? -1.0 : 1.0;
    const Vector2d c = s.RoadCentre(u).head<2>() + side * 5.6 * normal;
    if (!free_at(c, 3.0)) continue;
    const double z0 = ground_min(c, 2.0) - 0.05;
    const auto style = static_cast<std::uint8_t>(place.Uniform(0.0, 6.0));
    const double car_yaw = yaw + (side > 0 ? std::numbers::pi : 0.0);
    AddOrientedBox(g, c, 2.25, 0.9, car_yaw, z0, z0 + 0.95, Material::kCarPaint,
                   Material::kCarPaint, static_cast<std::uint8_t>(TerrainClass::kVehicle), style,
                   false);
    const Vector2d back(std::cos(car_yaw), std::sin(car_yaw));
    AddOrientedBox(g, c - 0.3 * back, 1.2, 0.78, car_yaw, z0 + 0.95, z0 + 1.45, Material::kGlass,
                   Material::kCarPaint, static_cast<std::uint8_t>(TerrainClass::kVehicle), style,
                   false);
    taken.push_back({c, 2.5});
    ++k;
  }
  for (int k = 0, tries = 0; k < config.trees && tries < 40 * config.trees + 40; ++tries) {
    const Vector2d c(place.Uniform(-limit, limit), place.Uniform(-limit, limit));
    const double crown = place.Uniform(1.5, 3.2), trunk_h = place.Uniform(1.8, 3.5);
    const auto style = static_cast<std::uint8_t>(place.Uniform(0.0, 2.0));
    if (std::abs(s.RoadDistance(c.x(), c.y())) < 7.0 + crown || !free_at(c, crown)) continue;
    const double z0 = s.GroundHeight(c.x(), c.y()) - 0.3;
    AddTrunk(g, {c.x(), c.y(), z0}, 0.12 + 0.05 * crown, trunk_h + 0.3 + crown * 0.5);
    AddCrown(g, {c.x(), c.y(), z0 + 0.3 + trunk_h + crown * 0.8}, crown, crown * 1.1, style);
    taken.push_back({c, crown});
    ++k;
  }
  g.static_triangles = g.triangles.size();
  return s;
}

Status WriteLabelledPly(const std::filesystem::path& path, const SceneGeometry& g) {
  const std::size_t nv = g.positions.size(), nt = g.triangles.size();
  std::vector<std::uint8_t> vlabel(nv, 0);
  for (std::size_t t = 0; t < nt; ++t)
    for (const std::uint32_t v : g.triangles[t]) vlabel[v] = g.labels[t];
  TriangleMesh colours;
  SceneToMesh(g, colours);
  const std::string header = fmt::format(
      "ply\nformat binary_little_endian 1.0\ncomment telemesh terrain: label 1 ground, 2 building, "
      "3 vegetation, "
      "4 vehicle\nelement vertex {}\nproperty float x\nproperty float y\nproperty float "
      "z\nproperty uchar red\n"
      "property uchar green\nproperty uchar blue\nproperty uchar label\nelement face {}\n"
      "property list uchar uint vertex_indices\nproperty uchar label\nend_header\n",
      nv, nt);
  std::vector<std::uint8_t> out(header.size() + nv * 16 + nt * 14);
  std::memcpy(out.data(), header.data(), header.size());
  std::uint8_t* p = out.data() + header.size();
  for (std::size_t v = 0; v < nv; ++v) {
    std::memcpy(p, g.positions[v].data(), 12);
    p[12] = colours.colors[v].r;
    p[13] = colours.colors[v].g;
    p[14] = colours.colors[v].b;
    p[15] = vlabel[v];
    p += 16;
  }
  for (std::size_t t = 0; t < nt; ++t) {
    p[0] = 3;
    std::memcpy(p + 1, g.triangles[t].data(), 12);
    p[13] = g.labels[t];
    p += 14;
  }
  return io::WriteFileAtomic(path, out);
}

}  // namespace telemesh::sim
