#include "telemesh/sim/floor.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>

#include <fmt/format.h>

#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace floor_impl {  // named: the stage builds as one unity file
namespace {

using Eigen::Vector2d;
using Eigen::Vector2f;
using Eigen::Vector3f;

constexpr float kCeiling = 2.8f;   // as the studio room
constexpr float kWall = 0.12f;     // wall thickness
constexpr float kCorridor = 1.6f;  // corridor width
constexpr float kDoorHalf = 0.45f, kDoorTop = 2.1f;
constexpr float kTile = 0.5f;  // as the studio room: large triangles cost the rasterizer
constexpr double kTwoPi = 2.0 * std::numbers::pi;

// A seeded uniform draw in [0, 1) for item `i` of stream `stream`.
double U(std::uint64_t seed, std::uint32_t stream, std::int64_t i) {
  return Uniform01(Mix64(StreamKey(seed, i, 7, stream)));
}

// A vertical rectangle over the segment a-b from z0 to z1, drawn from the side `normal` points to.
void VerticalRect(SceneGeometry& g, Vector2f a, Vector2f b, float z0, float z1,
                  const Vector2f& normal, Material material) {
  const Vector2f d = b - a;
  if (d.y() * normal.x() - d.x() * normal.y() < 0) std::swap(a, b);  // quad normal is (dy, -dx)
  g.AddTiledQuad({a.x(), a.y(), z0}, {b.x(), b.y(), z0}, {b.x(), b.y(), z1}, {a.x(), a.y(), z1},
                 material, kTile);
}

// A horizontal rectangle [x0, x1] x [y0, y1] at height z, facing up or down.
void HorizontalRect(SceneGeometry& g, float x0, float y0, float x1, float y1, float z, bool up,
                    Material material) {
  if (up) {
    g.AddTiledQuad({x0, y0, z}, {x1, y0, z}, {x1, y1, z}, {x0, y1, z}, material, kTile);
  } else {
    g.AddTiledQuad({x0, y0, z}, {x0, y1, z}, {x1, y1, z}, {x1, y0, z}, material, kTile);
  }
}

// A wall along x at y = y, over [x0, x1], seen from the side `normal_y` (+1 or -1) points to, with
// door openings [c - kDoorHalf, c + kDoorHalf] x [0, kDoorTop] at the centres `doors` (sorted).
void WallWithDoors(SceneGeometry& g, float y, float x0, float x1, float normal_y,
                   const std::vector<float>& doors) {
  const Vector2f n(0.0f, normal_y);
  float x = x0;
  for (const float c : doors) {
    const float h0 = std::max(x0, c - kDoorHalf), h1 = std::min(x1, c + kDoorHalf);
    if (h1 <= x0 || h0 >= x1) continue;
    if (h0 > x) VerticalRect(g, {x, y}, {h0, y}, 0.0f, kCeiling, n, Material::kWall);
    VerticalRect(g, {h0, y}, {h1, y}, kDoorTop, kCeiling, n, Material::kWall);  // lintel
    x = h1;
  }
  if (x1 > x) VerticalRect(g, {x, y}, {x1, y}, 0.0f, kCeiling, n, Material::kWall);
}

// Distance from p to the rectangle [lo, hi].
float RectDistance(const Vector2f& p, const Vector2f& lo, const Vector2f& hi) {
  const Vector2f d = (lo - p).cwiseMax(p - hi).cwiseMax(Vector2f::Zero());
  return d.norm();
}
float RectSegmentDistance(const Vector2f& a, const Vector2f& b, const Vector2f& lo,
                          const Vector2f& hi) {
  float best = 1e9f;
  for (int k = 0; k <= 32; ++k)
    best = std::min(best, RectDistance(a + (b - a) * (static_cast<float>(k) / 32.0f), lo, hi));
  return best;
}

struct Side {
  float y_near, y_far;  // interior: from the corridor wall to the back wall
  float sign;           // +1: rooms at +y
};

// One room: shell with its doorway, the door leaf, furniture along the three other walls.
void AddRoom(SceneGeometry& g, const FloorRoom& room, std::uint64_t seed, std::int64_t index) {
  const auto cell = static_cast<std::uint32_t>(index + 1);  // cell 0 is the corridor
  const Vector3f& lo = room.interior.min;
  const Vector3f& hi = room.interior.max;
  const float sign = room.inward.y();
  const float y_door = sign > 0 ? lo.y() : hi.y();  // the corridor wall's face
  const float y_back = sign > 0 ? hi.y() : lo.y();
  HorizontalRect(g, lo.x(), lo.y(), hi.x(), hi.y(), 0.0f, true, Material::kFloor);
  g.CloseChunk(cell);
  HorizontalRect(g, lo.x(), lo.y(), hi.x(), hi.y(), kCeiling, false, Material::kWall);
  g.CloseChunk(cell);
  VerticalRect(g, {lo.x(), y_back}, {hi.x(), y_back}, 0.0f, kCeiling, {0.0f, -sign},
               Material::kWall);
  g.CloseChunk(cell);
  VerticalRect(g, {lo.x(), lo.y()}, {lo.x(), hi.y()}, 0.0f, kCeiling, {1.0f, 0.0f},
               Material::kWall);
  g.CloseChunk(cell);
  VerticalRect(g, {hi.x(), lo.y()}, {hi.x(), hi.y()}, 0.0f, kCeiling, {-1.0f, 0.0f},
               Material::kWall);
  g.CloseChunk(cell);
  WallWithDoors(g, y_door, lo.x(), hi.x(), sign, {room.door_centre.x()});
  g.CloseChunk(cell);
  // The doorway through the wall's thickness: jambs, the lintel's underside, the threshold.
  const float dx = room.door_centre.x();
  const float ya = y_door - sign * kWall, yb = y_door;
  VerticalRect(g, {dx - kDoorHalf, ya}, {dx - kDoorHalf, yb}, 0.0f, kDoorTop, {1.0f, 0.0f},
               Material::kWall);
  VerticalRect(g, {dx + kDoorHalf, ya}, {dx + kDoorHalf, yb}, 0.0f, kDoorTop, {-1.0f, 0.0f},
               Material::kWall);
  HorizontalRect(g, dx - kDoorHalf, std::min(ya, yb), dx + kDoorHalf, std::max(ya, yb), kDoorTop,
                 false, Material::kWall);
  HorizontalRect(g, dx - kDoorHalf, std::min(ya, yb), dx + kDoorHalf, std::max(ya, yb), 0.0f, true,
                 Material::kFloor);
  g.CloseChunk(cell);
  // The door leaf, opened 90 degrees into the room on its hinge side.
  const bool hinge_left = U(seed, 3, index) < 0.5;
  const float hx = hinge_left ? dx - kDoorHalf + 0.005f : dx + kDoorHalf - 0.045f;
  Aabb leaf;
  leaf.Extend(Vector3f(hx, y_door + sign * 0.02f, 0.01f));
  leaf.Extend(Vector3f(hx + 0.04f, y_door + sign * 0.88f, 2.07f));
  g.AddBox(leaf, Material::kWood);
  g.CloseChunk(cell);
  // Furniture: three or four pieces against the back and side walls, clear of the doorway, the
  // door leaf, the way in and the stand.
  const Vector2f door_in = room.entry;
  std::vector<std::pair<Vector2f, Vector2f>> taken = {
      {Vector2f(leaf.min.x(), leaf.min.y()), Vector2f(leaf.max.x(), leaf.max.y())}};
  const int pieces = 3 + (U(seed, 4, index) < 0.5 ? 1 : 0);
  int order[kFurnitureKinds] = {0, 1, 2, 3, 4, 5};
  for (int i = kFurnitureKinds - 1; i > 0; --i) {  // Fisher-Yates, seeded
    const int j =
        static_cast<int>(U(seed, 5, index * 8 + i) * static_cast<double>(i + 1)) % (i + 1);
    std::swap(order[i], order[j]);
  }
  for (int p = 0; p < pieces; ++p) {
    const auto kind = static_cast<Furniture>(order[p]);
    const Vector2f size = FurnitureFootprint(kind);  // width along the wall, depth from it
    for (int attempt = 0; attempt < 40; ++attempt) {
      const std::int64_t key = (index * 16 + p) * 64 + attempt;
      const int wall = static_cast<int>(U(seed, 6, key) * 3.0) % 3;  // back, low-x, high-x
      const float gap = 0.05f;
      Vector2f back, a, b;  // back direction; footprint corners
      if (wall == 0) {
        back = {0.0f, sign};
        const float x0 =
            lo.x() + gap +
            static_cast<float>(U(seed, 7, key)) * (hi.x() - lo.x() - 2 * gap - size.x());
        a = {x0, sign > 0 ? y_back - gap - size.y() : y_back + gap};
        b = a + size;
      } else {
        back = {wall == 1 ? -1.0f : 1.0f, 0.0f};
        const float y0 =
            lo.y() + gap +
            static_cast<float>(U(seed, 7, key)) * (hi.y() - lo.y() - 2 * gap - size.x());
        a = {wall == 1 ? lo.x() + gap : hi.x() - gap - size.y(), y0};
        b = a + Vector2f(size.y(), size.x());
      }
      if (b.x() > hi.x() || b.y() > hi.y() || a.x() < lo.x() || a.y() < lo.y()) continue;
      bool ok = RectDistance(room.stand, a, b) > 1.1f &&
                RectSegmentDistance(room.door_centre, door_in, a, b) > 0.6f &&
                RectSegmentDistance(door_in, room.stand, a, b) > 0.6f;
      for (const auto& [ta, tb] : taken)
        ok = ok && (a.x() > tb.x() + 0.1f || b.x() < ta.x() - 0.1f || a.y() > tb.y() + 0.1f ||
                    b.y() < ta.y() - 0.1f);
      if (!ok) continue;
      AddFurniture(g, kind, a, back, cell);
      taken.emplace_back(a, b);
      break;
    }
  }
}

// The corridor: floor, ceiling and walls in sections of at most 2.5 m (so that culling skips the
// far ones), the long walls open at every door.
void AddCorridor(SceneGeometry& g, const Aabb& c, const std::vector<float>& doors_pos,
                 const std::vector<float>& doors_neg) {
  const float x0 = c.min.x(), x1 = c.max.x(), y0 = c.min.y(), y1 = c.max.y();
  const int sections = std::max(1, static_cast<int>(std::ceil((x1 - x0) / 2.5f)));
  for (int s = 0; s < sections; ++s) {
    const float a = x0 + (x1 - x0) * static_cast<float>(s) / static_cast<float>(sections);
    const float b = s + 1 == sections
                        ? x1
                        : x0 + (x1 - x0) * static_cast<float>(s + 1) / static_cast<float>(sections);
    HorizontalRect(g, a, y0, b, y1, 0.0f, true, Material::kFloor);
    g.CloseChunk();
    HorizontalRect(g, a, y0, b, y1, kCeiling, false, Material::kWall);
    g.CloseChunk();
    WallWithDoors(g, y1, a, b, -1.0f, doors_pos);
    g.CloseChunk();
    WallWithDoors(g, y0, a, b, 1.0f, doors_neg);
    g.CloseChunk();
  }
  VerticalRect(g, {x0, y0}, {x0, y1}, 0.0f, kCeiling, {1.0f, 0.0f}, Material::kWall);
  g.CloseChunk();
  VerticalRect(g, {x1, y0}, {x1, y1}, 0.0f, kCeiling, {-1.0f, 0.0f}, Material::kWall);
  g.CloseChunk();
}

// C-infinity ease from 0 (x <= 0) to 1 (x >= 1) with every derivative zero at both ends:
// f(x) / (f(x) + f(1 - x)), f(x) = exp(-1/x) (the standard smooth transition function).
template <typename S>
S Ease(S x) {
  using std::exp;
  if (kin::Value(x) <= 0.002) return S(0.0);  // f(0.002) = e^-500: zero to double precision
  if (kin::Value(x) >= 0.998) return S(1.0);
  const S f0 = exp(S(-1.0) / x), f1 = exp(S(-1.0) / (S(1.0) - x));
  return f0 / (f0 + f1);
}

// The ease's steepest slope (at x = 1/2, by symmetry), so that legs can be timed by peak speed.
double EasePeakSlope() { return Ease(kin::Jet(0.5, 1.0, 0.0)).d; }

template <typename S>
kin::Pose<S> Walk(const FloorScene& floor, S t) {
  using std::cos;
  using std::sin;
  const double T = floor.duration_s;
  // The walk repeats: shift t into [0, T) (a constant shift, so derivatives are unchanged).
  const double laps = std::floor(kin::Value(t) / T);
  const S tl = t - S(laps * T);
  const auto it = std::upper_bound(floor.walk.begin(), floor.walk.end(), kin::Value(tl),
                                   [](double v, const WalkLeg& leg) { return v < leg.t1; });
  const WalkLeg& leg = it == floor.walk.end() ? floor.walk.back() : *it;
  const S e = Ease((tl - S(leg.t0)) / S(leg.t1 - leg.t0));
  const S x = S(leg.p0.x()) + e * S(leg.p1.x() - leg.p0.x());
  const S y = S(leg.p0.y()) + e * S(leg.p1.y() - leg.p0.y());
  const S yaw = S(leg.yaw0) + e * S(leg.yaw1 - leg.yaw0);
  // Height and tilt vary slowly over the whole walk, in whole periods per walk.
  const S z = S(1.45) + S(0.1) * sin(S(kTwoPi / floor.height_period_s) * tl);
  const S pitch = S(-0.15) + S(0.3) * sin(S(kTwoPi / floor.tilt_period_s) * tl);
  using kin::operator+;
  const kin::V3<S> eye{x, y, z};
  const kin::V3<S> forward{cos(pitch) * cos(yaw), cos(pitch) * sin(yaw), sin(pitch)};
  return kin::LookAt(eye, eye + forward);
}

}  // namespace
}  // namespace floor_impl

kin::Pose<double> WalkPose(const FloorScene& floor, double t_s) {
  return floor_impl::Walk(floor, t_s);
}
kin::Pose<kin::Jet> WalkPose(const FloorScene& floor, kin::Jet t_s) {
  return floor_impl::Walk(floor, t_s);
}

Expected<FloorScene> BuildFloor(const FloorConfig& config) {
  using namespace floor_impl;  // NOLINT(google-build-using-namespace)
  using Eigen::Vector2d;
  using Eigen::Vector2f;
  using Eigen::Vector3f;
  if (!(config.area_m2 >= 30.0 && config.area_m2 <= 2000.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("floor area: {} m^2 is outside [30, 2000]", config.area_m2));
  }
  if (!(config.walk_mps > 0.05 && config.walk_mps <= 3.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("walking speed: {} m/s is outside (0.05, 3]", config.walk_mps));
  }
  if (!(config.turn_dps > 1.0 && config.turn_dps <= 360.0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("turning rate: {} deg/s is outside (1, 360]", config.turn_dps));
  }
  const std::uint64_t seed = config.seed;
  FloorScene f;
  // Layout. Two rows of n rooms (depths da, db) along a corridor of length L; the rooms' widths
  // fill L less n + 1 walls, so the area is L * corridor + (da + db) (L - (n + 1) wall).
  const double da = 4.2 + 0.8 * U(seed, 1, 0), db = 4.2 + 0.8 * U(seed, 1, 1);
  const double A = config.area_m2;
  const int n = std::clamp(static_cast<int>(std::lround(A / (kCorridor + da + db) / 4.6)), 1, 64);
  const double L = (A + (da + db) * (n + 1) * kWall) / (kCorridor + da + db);
  if (L - (n + 1) * static_cast<double>(kWall) < n * 2.0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("floor area: {} m^2 leaves rooms narrower than 2 m", A));
  }
  const float half = kCorridor / 2.0f;
  f.corridor.Extend(Vector3f(0.0f, -half, 0.0f));
  f.corridor.Extend(Vector3f(static_cast<float>(L), half, kCeiling));
  f.floor_area_m2 = L * kCorridor;
  std::vector<float> doors[2];
  for (int side = 0; side < 2; ++side) {
    const float sign = side == 0 ? 1.0f : -1.0f;
    const auto depth = static_cast<float>(side == 0 ? da : db);
    double raw[64], sum = 0;
    for (int i = 0; i < n; ++i) sum += raw[i] = 0.75 + 0.5 * U(seed, 2, side * 64 + i);
    const double room_total = L - (n + 1) * static_cast<double>(kWall);
    double x = kWall;
    for (int i = 0; i < n; ++i) {
      const double w = room_total * raw[i] / sum;
      FloorRoom r;
      const float y_near = sign * (half + kWall), y_far = sign * (half + kWall + depth);
      r.interior.Extend(Vector3f(static_cast<float>(x), std::min(y_near, y_far), 0.0f));
      r.interior.Extend(Vector3f(static_cast<float>(x + w), std::max(y_near, y_far), kCeiling));
      const double margin = 0.35 + kDoorHalf;
      const double door_x = x + margin + (w - 2 * margin) * U(seed, 8, side * 64 + i);
      r.door_centre = Vector2f(static_cast<float>(door_x), sign * (half + 0.5f * kWall));
      r.inward = Vector2f(0.0f, sign);
      r.entry = r.door_centre + 1.5f * r.inward;  // the leaf reaches 0.94 m in
      r.stand = Vector2f(static_cast<float>(x + 0.5 * w), sign * (half + kWall + 0.5f * depth));
      doors[side].push_back(r.door_centre.x());
      f.rooms.push_back(r);
      f.floor_area_m2 += w * depth;
      x += w + kWall;
    }
  }
  SceneGeometry& g = f.geometry;
  AddCorridor(g, f.corridor, doors[0], doors[1]);
  for (std::size_t i = 0; i < f.rooms.size(); ++i)
    AddRoom(g, f.rooms[i], seed, static_cast<std::int64_t>(i));
  // Cells: the corridor, then the rooms; portals: the doorways through the walls' thickness.
  g.cells.push_back(f.corridor);
  for (std::size_t i = 0; i < f.rooms.size(); ++i) {
    const FloorRoom& r = f.rooms[i];
    g.cells.push_back(r.interior);
    ScenePortal p;
    p.a = 0;
    p.b = static_cast<std::uint32_t>(i + 1);
    p.opening.Extend(Vector3f(r.door_centre.x() - kDoorHalf, r.inward.y() * half, 0.0f));
    p.opening.Extend(
        Vector3f(r.door_centre.x() + kDoorHalf, r.inward.y() * (half + kWall), kDoorTop));
    g.portals.push_back(p);
  }
  g.static_triangles = 0;  // the camera moves: nothing to reuse between frames

  // The walk: look around at the corridor's start, visit the +y rooms going out and the -y rooms
  // coming back (in, turn a full circle at the stand, out), and end where it began, facing +x.
  const double peak = EasePeakSlope();
  const double v = config.walk_mps, w = config.turn_dps * std::numbers::pi / 180.0;
  double t = 0, yaw = 0;
  Vector2d at(0.8, 0.0);
  const auto walk_to = [&](const Vector2d& to, std::optional<double> face) {
    const Vector2d d = to - at;
    double target = face ? *face : (d.norm() > 1e-6 ? std::atan2(d.y(), d.x()) : yaw);
    target += kTwoPi * std::round((yaw - target) / kTwoPi);  // the shorter way round
    const double dur = std::max({peak * d.norm() / v, peak * std::abs(target - yaw) / w, 0.5});
    f.walk.push_back({t, t + dur, at, to, yaw, target});
    t += dur;
    at = to;
    yaw = target;
  };
  const auto look_around = [&] {
    const double dur = peak * kTwoPi / w;
    f.walk.push_back({t, t + dur, at, at, yaw, yaw + kTwoPi});
    t += dur;
    yaw += kTwoPi;
  };
  look_around();
  std::vector<const FloorRoom*> order;
  for (const FloorRoom& r : f.rooms)
    if (r.inward.y() > 0) order.push_back(&r);
  for (auto it = f.rooms.rbegin(); it != f.rooms.rend(); ++it)
    if (it->inward.y() < 0) order.push_back(&*it);
  for (const FloorRoom* r : order) {
    const Vector2d door = r->door_centre.cast<double>();
    walk_to({door.x(), 0.0}, std::nullopt);
    walk_to(r->entry.cast<double>(), std::nullopt);
    walk_to(r->stand.cast<double>(), std::nullopt);
    look_around();
    walk_to(r->entry.cast<double>(), std::nullopt);
    walk_to({door.x(), 0.0}, std::nullopt);
  }
  walk_to({0.8, 0.0}, std::nullopt);
  walk_to({0.8, 0.0}, kTwoPi * std::round(yaw / kTwoPi));  // face +x again: the walk repeats
  f.duration_s = t;
  f.height_period_s = t / std::max(1.0, std::round(t / 7.0));
  f.tilt_period_s = t / std::max(1.0, std::round(t / 6.5));
  return f;
}

}  // namespace telemesh::sim
