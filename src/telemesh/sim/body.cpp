#include "telemesh/sim/body.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>
#include <Eigen/Geometry>

#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Vector3f;
constexpr float kDeg = std::numbers::pi_v<float> / 180.0f;

// One part of the body: a tapered capsule (a -> b, radius r0 -> r1) or an axis-aligned ellipsoid
// (centre a, semi-axes `radii`), attached to one bone.
struct Part {
  bool ellipsoid = false;
  Vector3f a = Vector3f::Zero(), b = Vector3f::Zero();
  float r0 = 0, r1 = 0;
  Vector3f radii = Vector3f::Ones();
  Bone bone = kPelvis;
};

// Signed distance to a tapered capsule (not exact for strong tapers, exact enough for meshing its
// zero set).
float CapsuleSdf(const Part& c, const Vector3f& p) {
  const Vector3f ab = c.b - c.a;
  const float h = std::clamp((p - c.a).dot(ab) / ab.squaredNorm(), 0.0f, 1.0f);
  return (p - c.a - h * ab).norm() - (c.r0 + (c.r1 - c.r0) * h);
}

// Quilez's bound for the ellipsoid distance: k0 (k0 - 1) / k1.
float EllipsoidSdf(const Part& e, const Vector3f& p) {
  const Vector3f q = p - e.a;
  const float k0 = q.cwiseQuotient(e.radii).norm();
  const float k1 = q.cwiseQuotient(e.radii.cwiseProduct(e.radii)).norm();
  return k1 > 1e-12f ? k0 * (k0 - 1.0f) / k1 : -e.radii.minCoeff();
}

float PartSdf(const Part& part, const Vector3f& p) {
  return part.ellipsoid ? EllipsoidSdf(part, p) : CapsuleSdf(part, p);
}

// Quilez's polynomial smooth minimum: blends two distances within `k` of each other, C1-continuous.
float SmoothMin(float a, float b, float k) {
  const float h = std::max(k - std::abs(a - b), 0.0f) / k;
  return std::min(a, b) - h * h * k * 0.25f;
}

struct Skeleton {
  std::array<Vector3f, kNumBones> joints;
  std::vector<Part> parts;
  Vector3f head_centre;
};

// Proportions of a 1.75 m adult (after Winter's anthropometric segment lengths), scaled by height
// and girth.
Skeleton MakeSkeleton(const BodyParams& bp) {
  const float s = static_cast<float>(bp.height_m / 1.75);
  const float g = static_cast<float>(bp.girth);
  auto P = [s](float x, float y, float z) { return Vector3f(x * s, y * s, z * s); };
  Skeleton sk;
  const float arm_out = 35.0f * kDeg;  // rest-pose abduction keeps arms clear of the torso
  const Vector3f arm_dir(std::sin(arm_out), 0.0f, -std::cos(arm_out));
  std::array<Vector3f, kNumBones>& j = sk.joints;
  j[kPelvis] = P(0, 0, 0.95f);
  j[kSpine] = P(0, 0, 1.05f);
  j[kChest] = P(0, 0, 1.25f);
  j[kNeck] = P(0, 0, 1.45f);
  j[kHead] = P(0, 0, 1.56f);
  sk.head_centre = P(0, 0.0f, 1.635f);
  for (int side = 0; side < 2; ++side) {
    const float sx = side == 0 ? 1.0f : -1.0f;
    const Vector3f dir(sx * arm_dir.x(), 0.0f, arm_dir.z());
    const Vector3f shoulder = P(sx * 0.185f * g, 0, 1.42f);
    const Vector3f elbow = shoulder + dir * (0.29f * s);
    const Vector3f wrist = elbow + dir * (0.255f * s);
    const Vector3f hand_end = wrist + dir * (0.09f * s);
    const Vector3f hip = P(sx * 0.095f * g, 0, 0.92f);
    const Vector3f knee = P(sx * 0.105f * g, 0, 0.50f);
    const Vector3f ankle = P(sx * 0.11f * g, 0.01f, 0.085f);
    const Vector3f toe = P(sx * 0.12f * g, -0.15f, 0.03f);
    const Bone ua = side == 0 ? kUpperArmL : kUpperArmR, fa = side == 0 ? kForearmL : kForearmR;
    const Bone hd = side == 0 ? kHandL : kHandR, th = side == 0 ? kThighL : kThighR;
    const Bone sh = side == 0 ? kShinL : kShinR, ft = side == 0 ? kFootL : kFootR;
    j[ua] = shoulder;
    j[fa] = elbow;
    j[hd] = wrist;
    j[th] = hip;
    j[sh] = knee;
    j[ft] = ankle;
    sk.parts.push_back(
        {false, shoulder, elbow, 0.052f * s * g, 0.040f * s * g, Vector3f::Ones(), ua});
    sk.parts.push_back({false, elbow, wrist, 0.039f * s * g, 0.028f * s * g, Vector3f::Ones(), fa});
    sk.parts.push_back(
        {false, wrist + dir * (0.02f * s), hand_end, 0.03f * s, 0.024f * s, Vector3f::Ones(), hd});
    sk.parts.push_back({false, hip, knee, 0.085f * s * g, 0.054f * s * g, Vector3f::Ones(), th});
    sk.parts.push_back({false, knee, ankle, 0.052f * s * g, 0.034f * s * g, Vector3f::Ones(), sh});
    sk.parts.push_back(
        {false, ankle + P(0, 0, -0.03f), toe, 0.042f * s, 0.03f * s, Vector3f::Ones(), ft});
  }
  auto E = [&](Vector3f c, Vector3f r, Bone b) { sk.parts.push_back({true, c, c, 0, 0, r, b}); };
  E(P(0, 0.005f, 0.97f), Vector3f(0.165f * s * g, 0.11f * s * g, 0.12f * s), kPelvis);
  E(P(0, 0.0f, 1.12f), Vector3f(0.145f * s * g, 0.095f * s * g, 0.14f * s), kSpine);
  E(P(0, 0.0f, 1.30f), Vector3f(0.175f * s * g, 0.105f * s * g, 0.15f * s), kChest);
  sk.parts.push_back({false, P(-0.15f * g, 0.005f, 1.41f), P(0.15f * g, 0.005f, 1.41f),
                      0.06f * s * g, 0.06f * s * g, Vector3f::Ones(), kChest});
  sk.parts.push_back({false, P(0, 0.01f, 1.40f), P(0, 0.005f, 1.57f), 0.052f * s, 0.05f * s,
                      Vector3f::Ones(), kNeck});
  E(sk.head_centre, Vector3f(0.078f, 0.095f, 0.115f) * s, kHead);
  E(P(0, -0.092f, 1.625f), Vector3f(0.014f, 0.02f, 0.026f) * s,
    kHead);  // nose: shows where the face is
  return sk;
}

float BodySdf(const Skeleton& sk, float k, const Vector3f& p) {
  float d = 1e9f;
  for (const Part& part : sk.parts) d = SmoothMin(d, PartSdf(part, p), k);
  return d;
}

Material VertexMaterial(const Skeleton& sk, Bone bone, const Vector3f& p, float s) {
  switch (bone) {
    case kHead: {
      const Vector3f q = p - sk.head_centre;
      const bool hair = q.z() > 0.035f * s || (q.y() > -0.01f * s && q.z() > -0.07f * s);
      return hair ? Material::kHair : Material::kSkin;
    }
    case kNeck:
    case kHandL:
    case kHandR:
      return Material::kSkin;
    case kForearmL:
    case kForearmR: {
      const Vector3f e = sk.joints[bone], w = sk.joints[bone == kForearmL ? kHandL : kHandR];
      const float h = (p - e).dot(w - e) / (w - e).squaredNorm();
      return h < 0.55f ? Material::kShirt : Material::kSkin;  // sleeves rolled to mid-forearm
    }
    case kChest:
    case kSpine:
    case kUpperArmL:
    case kUpperArmR:
      return Material::kShirt;
    case kPelvis:
      return p.z() > 1.0f * s ? Material::kShirt : Material::kTrousers;
    case kFootL:
    case kFootR:
      return Material::kShoes;
    default:
      return Material::kTrousers;
  }
}

// Value in [-0.5, 0.5) of a hash of the integer cell containing p / cell (crisp fine detail, one
// hash).
inline float CellNoise(const Vector3f& p, float cell_x, float cell_y, float cell_z,
                       std::uint64_t salt) {
  const auto ix = static_cast<std::int64_t>(FastFloor(p.x() * (1.0f / cell_x)));
  const auto iy = static_cast<std::int64_t>(FastFloor(p.y() * (1.0f / cell_y)));
  const auto iz = static_cast<std::int64_t>(FastFloor(p.z() * (1.0f / cell_z)));
  const std::uint64_t h = Mix64((static_cast<std::uint64_t>(ix) * 0x9E3779B97F4A7C15ull) ^
                                (static_cast<std::uint64_t>(iy) * 0xC2B2AE3D27D4EB4Full) ^
                                (static_cast<std::uint64_t>(iz) * 0x165667B19E3779F9ull) ^ salt);
  return Uniform01(h) - 0.5f;
}

float Fract(float x) { return x - static_cast<float>(FastFloor(x)); }

Eigen::Matrix3f Rx(float a) { return Eigen::AngleAxisf(a, Vector3f::UnitX()).toRotationMatrix(); }
Eigen::Matrix3f Ry(float a) { return Eigen::AngleAxisf(a, Vector3f::UnitY()).toRotationMatrix(); }
Eigen::Matrix3f Rz(float a) { return Eigen::AngleAxisf(a, Vector3f::UnitZ()).toRotationMatrix(); }

// Rotation R about the point j: p -> j + R (p - j).
Transform3f RotAbout(const Vector3f& j, const Eigen::Matrix3f& R) {
  return Transform3f::FromRt(R, j - R * j);
}

}  // namespace

Eigen::Vector3f Albedo(Material material, const Eigen::Vector3f& p, std::uint8_t style) {
  const auto grain_at = [&p] { return CellNoise(p, 0.002f, 0.002f, 0.002f, 17); };  // 2 mm detail
  switch (material) {
    case Material::kSkin:
      return Vector3f(0.80f, 0.60f, 0.48f) * (1.0f + 0.08f * grain_at());
    case Material::kHair:
      return Vector3f(0.09f, 0.065f, 0.05f) *
             (1.0f + 0.5f * CellNoise(p, 0.002f, 0.002f, 0.02f, 3));
    case Material::kShirt: {
      Vector3f c;
      if (style == 0) {  // blue shirt, 4 cm period white stripes
        c = Fract(p.z() / 0.04f) < 0.25f ? Vector3f(0.88f, 0.88f, 0.86f)
                                         : Vector3f(0.16f, 0.32f, 0.68f);
      } else {  // red-and-dark check, 5 cm
        const bool a = Fract(p.z() / 0.05f) < 0.5f, b = Fract((p.x() + p.y()) / 0.05f) < 0.5f;
        c = a != b ? Vector3f(0.72f, 0.14f, 0.12f) : Vector3f(0.25f, 0.08f, 0.08f);
      }
      return c * (1.0f + 0.25f * grain_at());  // weave
    }
    case Material::kTrousers: {  // denim: 4 mm diagonal twill
      const float twill = Fract((p.x() + p.y() + p.z()) / 0.004f) < 0.5f ? 1.12f : 0.88f;
      return Vector3f(0.20f, 0.24f, 0.38f) * (twill + 0.3f * grain_at());
    }
    case Material::kShoes:
      return Vector3f(0.09f, 0.08f, 0.08f) * (1.0f + 0.3f * grain_at());
    case Material::kFloor: {  // 15 cm oak planks along x, each its own tone, grain stretched along
                              // the plank
      const float plank = CellNoise(p, 1.2f, 0.15f, 1.0f, 5);
      const float g2 = CellNoise(p, 0.03f, 0.002f, 1.0f, 9);
      const bool seam = Fract(p.y() * (1.0f / 0.15f)) < 0.02f;
      const Vector3f c = Vector3f(0.62f, 0.45f, 0.28f) * (1.0f + 0.35f * plank + 0.2f * g2);
      return seam ? Vector3f(c * 0.5f) : c;
    }
    case Material::kWall:
      return Vector3f(0.82f, 0.80f, 0.74f) *
             (1.0f + 0.06f * CellNoise(p, 0.005f, 0.005f, 0.005f, 11));
    case Material::kWood:
      return Vector3f(0.50f, 0.33f, 0.19f) *
             (1.0f + 0.3f * CellNoise(p, 0.004f, 0.004f, 0.04f, 13));
    case Material::kFabric:
      return Vector3f(0.35f, 0.45f, 0.32f) * (1.0f + 0.3f * grain_at());
    case Material::kMetal:
      return Vector3f(0.55f, 0.56f, 0.58f) * (1.0f + 0.1f * grain_at());
    case Material::kTerrain: {
      const float d = std::abs(p.z());  // distance to the road centre line
      if (d < 3.5f) {
        if (d > 3.15f && d < 3.3f) return Vector3f(0.85f, 0.85f, 0.82f);  // edge line
        if (d < 0.07f && Fract(p.x() * 0.1f + p.y() * 0.07f) < 0.6f)
          return Vector3f(0.8f, 0.7f, 0.2f);
        return Vector3f(0.13f, 0.13f, 0.14f) *
               (1.0f + 0.35f * CellNoise(p, 0.04f, 0.04f, 100.0f, 21));
      }
      if (d < 4.6f)
        return Vector3f(0.45f, 0.41f, 0.35f) *
               (1.0f + 0.4f * CellNoise(p, 0.05f, 0.05f, 100.0f, 23));
      const float patch = CellNoise(p, 7.0f, 5.0f, 1000.0f, 25);
      return Vector3f(0.22f + 0.2f * patch, 0.38f + 0.1f * patch, 0.12f) *
             (1.0f + 0.3f * CellNoise(p, 0.08f, 0.08f, 1000.0f, 27));
    }
    case Material::kFacade: {  // plaster in one of four tones, windows 2.5 m apart on 3 m storeys
      static const Vector3f kTones[4] = {{0.78f, 0.72f, 0.62f},
                                         {0.62f, 0.60f, 0.58f},
                                         {0.70f, 0.45f, 0.35f},
                                         {0.85f, 0.84f, 0.80f}};
      const float u = Fract(p.x() / 2.5f), v = Fract(p.y() / 3.0f);
      if (p.y() > 0.8f && u > 0.3f && u < 0.7f && v > 0.3f && v < 0.8f)
        return Vector3f(0.10f, 0.13f, 0.17f);
      return kTones[style & 3] * (1.0f + 0.08f * CellNoise(p, 0.02f, 0.02f, 100.0f, 29));
    }
    case Material::kRoof:
      return Vector3f(0.30f, 0.27f, 0.26f) * (1.0f + 0.3f * CellNoise(p, 0.1f, 0.1f, 0.1f, 31));
    case Material::kBark:
      return Vector3f(0.30f, 0.22f, 0.15f) * (1.0f + 0.4f * CellNoise(p, 0.02f, 0.02f, 0.1f, 33));
    case Material::kLeaves: {
      const Vector3f base =
          style & 1 ? Vector3f(0.16f, 0.34f, 0.10f) : Vector3f(0.24f, 0.42f, 0.14f);
      return base * (1.0f + 0.5f * CellNoise(p, 0.12f, 0.12f, 0.12f, 35));
    }
    case Material::kCarPaint: {
      static const Vector3f kPaints[6] = {{0.70f, 0.08f, 0.06f}, {0.08f, 0.20f, 0.55f},
                                          {0.85f, 0.85f, 0.85f}, {0.08f, 0.08f, 0.09f},
                                          {0.50f, 0.52f, 0.55f}, {0.80f, 0.65f, 0.10f}};
      return kPaints[style % 6];
    }
    case Material::kGlass:
      return Vector3f(0.07f, 0.09f, 0.11f);
  }
  return Vector3f::Constant(0.5f);
}

float MaterialLuminance(Material material) {
  switch (material) {
    case Material::kSkin:
      return 0.64f;
    case Material::kHair:
      return 0.07f;
    case Material::kShirt:
      return 0.35f;
    case Material::kTrousers:
      return 0.24f;
    case Material::kShoes:
      return 0.08f;
    case Material::kFloor:
      return 0.48f;
    case Material::kWall:
      return 0.80f;
    case Material::kWood:
      return 0.36f;
    case Material::kFabric:
      return 0.42f;
    case Material::kMetal:
      return 0.56f;
    case Material::kTerrain:
      return 0.3f;
    case Material::kFacade:
      return 0.6f;
    case Material::kRoof:
      return 0.27f;
    case Material::kBark:
      return 0.22f;
    case Material::kLeaves:
      return 0.3f;
    case Material::kCarPaint:
      return 0.4f;
    case Material::kGlass:
      return 0.09f;
  }
  return 0.5f;
}

Expected<BodyModel> BuildBody(const BodyParams& params, const Parallel& pool) {
  if (!(params.height_m >= 1.0 && params.height_m <= 2.3)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("body height {} m is outside [1.0, 2.3]", params.height_m));
  }
  if (!(params.girth >= 0.6 && params.girth <= 1.6)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("body girth {} is outside [0.6, 1.6]", params.girth));
  }
  if (!(params.voxel_m >= 0.003 && params.voxel_m <= 0.05)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("body voxel {} m is outside [0.003, 0.05]", params.voxel_m));
  }
  const Skeleton sk = MakeSkeleton(params);
  const float s = static_cast<float>(params.height_m / 1.75);
  const float k = static_cast<float>(params.blend_m) * s;
  const float h = static_cast<float>(params.voxel_m);

  Aabb box;
  for (const Part& part : sk.parts) {
    const float r = part.ellipsoid ? part.radii.maxCoeff() : std::max(part.r0, part.r1);
    box.Extend(Vector3f(part.a.array() - r));
    box.Extend(Vector3f(part.a.array() + r));
    box.Extend(Vector3f(part.b.array() - r));
    box.Extend(Vector3f(part.b.array() + r));
  }
  const Vector3f origin = box.min - Vector3f::Constant(2 * h);
  const Vector3f size = box.Size() + Vector3f::Constant(4 * h);
  const int nx = static_cast<int>(std::ceil(size.x() / h)) + 1;
  const int ny = static_cast<int>(std::ceil(size.y() / h)) + 1;
  const int nz = static_cast<int>(std::ceil(size.z() / h)) + 1;
  const auto idx = [nx, ny](int x, int y, int z) {
    return (static_cast<std::size_t>(z) * static_cast<std::size_t>(ny) +
            static_cast<std::size_t>(y)) *
               static_cast<std::size_t>(nx) +
           static_cast<std::size_t>(x);
  };
  const auto at = [&](int x, int y, int z) {
    return Vector3f(origin + h * Vector3f(float(x), float(y), float(z)));
  };

  // Sample the distance field on the grid.
  std::vector<float> sdf(static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny) *
                         static_cast<std::size_t>(nz));
  pool.For(0, nz, 1, [&](std::int64_t z0, std::int64_t z1) {
    for (int z = static_cast<int>(z0); z < static_cast<int>(z1); ++z)
      for (int y = 0; y < ny; ++y)
        for (int x = 0; x < nx; ++x) sdf[idx(x, y, z)] = BodySdf(sk, k, at(x, y, z));
  });

  // Surface nets (Gibson 1998): one vertex per cell that the surface crosses, at the mean of its
  // edge crossings.
  BodyModel body;
  body.params = params;
  body.joints = sk.joints;
  body.parents = {-1,         kPelvis,   kSpine,  kChest,     kNeck,     kChest,
                  kUpperArmL, kForearmL, kChest,  kUpperArmR, kForearmR, kPelvis,
                  kThighL,    kShinL,    kPelvis, kThighR,    kShinR};
  std::vector<std::int32_t> cell_vertex(sdf.size(), -1);
  static constexpr int kCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0},
                                        {0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1}};
  static constexpr int kEdge[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                       {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  for (int z = 0; z + 1 < nz; ++z) {
    for (int y = 0; y + 1 < ny; ++y) {
      for (int x = 0; x + 1 < nx; ++x) {
        float v[8];
        int inside = 0;
        for (int c = 0; c < 8; ++c) {
          v[c] = sdf[idx(x + kCorner[c][0], y + kCorner[c][1], z + kCorner[c][2])];
          inside += v[c] < 0 ? 1 : 0;
        }
        if (inside == 0 || inside == 8) continue;
        Vector3f sum = Vector3f::Zero();
        int n = 0;
        for (const auto& e : kEdge) {
          const float a = v[e[0]], b = v[e[1]];
          if ((a < 0) == (b < 0)) continue;
          const float t = a / (a - b);
          const Vector3f pa =
              Eigen::Vector3i(kCorner[e[0]][0], kCorner[e[0]][1], kCorner[e[0]][2]).cast<float>();
          const Vector3f pb =
              Eigen::Vector3i(kCorner[e[1]][0], kCorner[e[1]][1], kCorner[e[1]][2]).cast<float>();
          sum += pa + t * (pb - pa);
          ++n;
        }
        cell_vertex[idx(x, y, z)] = static_cast<std::int32_t>(body.rest.positions.size());
        body.rest.positions.push_back(at(x, y, z) + h * sum / static_cast<float>(n));
      }
    }
  }
  // One quad per grid edge with a sign change, joining the four cells around that edge; wound so
  // that its normal points from inside (negative) to outside.
  for (int z = 1; z + 1 < nz; ++z) {
    for (int y = 1; y + 1 < ny; ++y) {
      for (int x = 1; x + 1 < nx; ++x) {
        const float s0 = sdf[idx(x, y, z)];
        for (int axis = 0; axis < 3; ++axis) {
          const int dx = axis == 0, dy = axis == 1, dz = axis == 2;
          const float s1 = sdf[idx(x + dx, y + dy, z + dz)];
          if ((s0 < 0) == (s1 < 0)) continue;
          // The four cells sharing this edge: offsets in the two other axes.
          std::int32_t q[4];
          const int u = (axis + 1) % 3, w = (axis + 2) % 3;
          const int du[4] = {0, -1, -1, 0}, dw[4] = {0, 0, -1, -1};
          bool ok = true;
          for (int c = 0; c < 4; ++c) {
            int o[3] = {x, y, z};
            o[u] += du[c];
            o[w] += dw[c];
            q[c] = cell_vertex[idx(o[0], o[1], o[2])];
            ok = ok && q[c] >= 0;
          }
          if (!ok) continue;
          const bool flip = s0 > s1;  // outside at the low end: normal points to -axis
          const auto U32 = [](std::int32_t i) { return static_cast<std::uint32_t>(i); };
          if (!flip) {
            body.rest.triangles.push_back({U32(q[0]), U32(q[1]), U32(q[2])});
            body.rest.triangles.push_back({U32(q[0]), U32(q[2]), U32(q[3])});
          } else {
            body.rest.triangles.push_back({U32(q[0]), U32(q[2]), U32(q[1])});
            body.rest.triangles.push_back({U32(q[0]), U32(q[3]), U32(q[2])});
          }
        }
      }
    }
  }
  if (body.rest.triangles.empty())
    return MakeError(ErrorCode::kInternal, "body meshing produced no triangles");
  body.rest.ComputeVertexNormals();

  // Skin binding: each part's weight falls off with how much farther it is than the nearest part
  // (tau ~ 1.2 cm), so joints blend smoothly over the smooth-union region; the four strongest bones
  // are kept.
  const std::size_t nv = body.rest.positions.size();
  body.bones.resize(nv);
  body.weights.resize(nv);
  body.materials.resize(nv);
  body.rest.colors.resize(nv);
  const float tau = 0.012f * s;
  pool.For(0, static_cast<std::int64_t>(nv), 1024, [&](std::int64_t b0, std::int64_t b1) {
    for (std::int64_t i = b0; i < b1; ++i) {
      const Vector3f& p = body.rest.positions[static_cast<std::size_t>(i)];
      std::array<float, kNumBones> bw{};
      float dmin = 1e9f;
      std::vector<float> d(sk.parts.size());
      for (std::size_t j = 0; j < sk.parts.size(); ++j) {
        d[j] = PartSdf(sk.parts[j], p);
        dmin = std::min(dmin, d[j]);
      }
      for (std::size_t j = 0; j < sk.parts.size(); ++j)
        bw[sk.parts[j].bone] += std::exp(-(d[j] - dmin) / tau);
      std::array<std::uint8_t, kNumBones> order;
      for (int b = 0; b < kNumBones; ++b)
        order[static_cast<std::size_t>(b)] = static_cast<std::uint8_t>(b);
      std::partial_sort(order.begin(), order.begin() + 4, order.end(),
                        [&](std::uint8_t a, std::uint8_t b) {
                          return bw[a] > bw[b] || (bw[a] == bw[b] && a < b);
                        });
      float total = 0;
      for (int c = 0; c < 4; ++c) total += bw[order[static_cast<std::size_t>(c)]];
      auto& vb = body.bones[static_cast<std::size_t>(i)];
      auto& vw = body.weights[static_cast<std::size_t>(i)];
      for (int c = 0; c < 4; ++c) {
        vb[static_cast<std::size_t>(c)] = order[static_cast<std::size_t>(c)];
        vw[static_cast<std::size_t>(c)] = bw[order[static_cast<std::size_t>(c)]] / total;
      }
      const Material m = VertexMaterial(sk, static_cast<Bone>(vb[0]), p, s);
      body.materials[static_cast<std::size_t>(i)] = m;
      const Vector3f c = Albedo(m, p, params.shirt_style).cwiseMin(1.0f).cwiseMax(0.0f) * 255.0f;
      body.rest.colors[static_cast<std::size_t>(i)] = {
          static_cast<std::uint8_t>(std::lround(c.x())),
          static_cast<std::uint8_t>(std::lround(c.y())),
          static_cast<std::uint8_t>(std::lround(c.z()))};
    }
  });
  return body;
}

Expected<Motion> ParseMotion(std::string_view name) {
  if (name == "idle") return Motion::kIdle;
  if (name == "wave") return Motion::kWave;
  if (name == "turn") return Motion::kTurn;
  if (name == "walk") return Motion::kWalk;
  if (name == "talk") return Motion::kTalk;
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("motion '{}' is not one of idle, wave, turn, walk, talk", name));
}

std::string_view MotionName(Motion m) {
  switch (m) {
    case Motion::kIdle:
      return "idle";
    case Motion::kWave:
      return "wave";
    case Motion::kTurn:
      return "turn";
    case Motion::kWalk:
      return "walk";
    case Motion::kTalk:
      return "talk";
  }
  return "idle";
}

Pose ComputePose(const BodyModel& body, Motion motion, double t_s,
                 const Transform3d& T_world_person, double phase_s) {
  const float t = static_cast<float>(t_s + phase_s);
  const float two_pi = 2.0f * std::numbers::pi_v<float>;
  const auto wave = [&](float hz, float ph = 0.0f) { return std::sin(two_pi * hz * t + ph); };
  std::array<Eigen::Matrix3f, kNumBones> R;
  R.fill(Eigen::Matrix3f::Identity());
  Vector3f root_offset = Vector3f::Zero();
  float yaw = 0.0f;

  // Idle base: weight shift, breathing, a glance around, arms relaxed closer to the body.
  root_offset.x() = 0.015f * wave(0.2f);
  R[kPelvis] = Rz(3.0f * kDeg * wave(0.1f));
  R[kSpine] = Ry(-1.5f * kDeg * wave(0.2f));
  R[kChest] = Rx(1.0f * kDeg * wave(0.25f));
  R[kHead] = Rz(6.0f * kDeg * wave(0.13f, 1.0f)) * Rx(2.0f * kDeg * wave(0.17f));
  R[kUpperArmL] = Ry(20.0f * kDeg) * Rx(3.0f * kDeg * wave(0.2f));
  R[kUpperArmR] = Ry(-20.0f * kDeg) * Rx(-3.0f * kDeg * wave(0.2f));
  R[kForearmL] = Rx(-10.0f * kDeg);
  R[kForearmR] = Rx(-10.0f * kDeg);

  switch (motion) {
    case Motion::kIdle:
      break;
    case Motion::kWave:
      R[kUpperArmR] = Ry(55.0f * kDeg) * Rx(-10.0f * kDeg);
      R[kForearmR] = Ry((80.0f + 25.0f * wave(1.5f)) * kDeg);
      R[kHandR] = Ry(10.0f * kDeg * wave(1.5f, 0.6f));
      break;
    case Motion::kTurn:
      yaw = two_pi * t / 10.0f;
      break;
    case Motion::kWalk: {
      // A circle of radius 0.6 m at 1 rad/s (0.6 m/s), facing along the path; a stride cycle of 0.9
      // Hz.
      const float radius = 0.6f, omega = 1.0f, phi = omega * t;
      root_offset = Vector3f(radius * std::sin(phi), -radius * std::cos(phi), 0.0f);
      yaw = phi + std::numbers::pi_v<float> / 2.0f;
      const float cyc = wave(0.9f), cyc90 = wave(0.9f, std::numbers::pi_v<float> / 2.0f);
      root_offset.z() = 0.015f * std::abs(cyc) - 0.01f;
      R[kThighL] = Rx(-25.0f * kDeg * cyc);
      R[kThighR] = Rx(25.0f * kDeg * cyc);
      R[kShinL] = Rx((5.0f + 40.0f * std::max(0.0f, cyc90)) * kDeg);
      R[kShinR] = Rx((5.0f + 40.0f * std::max(0.0f, -cyc90)) * kDeg);
      R[kUpperArmL] = Ry(20.0f * kDeg) * Rx(20.0f * kDeg * cyc);
      R[kUpperArmR] = Ry(-20.0f * kDeg) * Rx(-20.0f * kDeg * cyc);
      R[kPelvis] = Rz(5.0f * kDeg * cyc);
      break;
    }
    case Motion::kTalk:
      R[kHead] = Rz(10.0f * kDeg * wave(0.23f)) * Rx(6.0f * kDeg * wave(0.7f));
      R[kUpperArmL] = Ry(15.0f * kDeg) * Rx(-20.0f * kDeg);
      R[kUpperArmR] = Ry(-15.0f * kDeg) * Rx(-20.0f * kDeg);
      R[kForearmL] = Rx(-(60.0f + 20.0f * wave(0.9f)) * kDeg);
      R[kForearmR] = Rx(-(60.0f + 20.0f * wave(0.9f, 2.0f)) * kDeg);
      R[kHandL] = Rz(20.0f * kDeg * wave(0.6f));
      R[kHandR] = Rz(-20.0f * kDeg * wave(0.6f, 1.3f));
      break;
  }
  const Vector3f& pelvis = body.joints[kPelvis];
  Pose pose;
  const Transform3f place = T_world_person.cast<float>() *
                            Transform3f::FromRt(Eigen::Matrix3f::Identity(), root_offset) *
                            RotAbout(pelvis, Rz(yaw));
  for (int b = 0; b < kNumBones; ++b) {
    const int parent = body.parents[static_cast<std::size_t>(b)];
    const Transform3f local =
        RotAbout(body.joints[static_cast<std::size_t>(b)], R[static_cast<std::size_t>(b)]);
    pose[static_cast<std::size_t>(b)] =
        (parent < 0 ? place : pose[static_cast<std::size_t>(parent)]) * local;
  }
  return pose;
}

void SkinBody(const BodyModel& body, const Pose& pose, const Parallel& pool, TriangleMesh& out) {
  const std::size_t nv = body.rest.positions.size();
  if (out.triangles.size() != body.rest.triangles.size()) {
    out.triangles = body.rest.triangles;
    out.colors = body.rest.colors;
  }
  out.positions.resize(nv);
  out.normals.resize(nv);
  // Linear blend skinning (Magnenat-Thalmann et al. 1988): v = sum_i w_i M_i v_rest; normals by the
  // blended rotation, renormalized.
  pool.For(0, static_cast<std::int64_t>(nv), 4096, [&](std::int64_t b0, std::int64_t b1) {
    for (std::int64_t i = b0; i < b1; ++i) {
      const auto u = static_cast<std::size_t>(i);
      Eigen::Matrix3f Rb = Eigen::Matrix3f::Zero();
      Vector3f tb = Vector3f::Zero();
      for (std::size_t c = 0; c < 4; ++c) {
        const float w = body.weights[u][c];
        if (w == 0.0f) continue;
        const Transform3f& M = pose[body.bones[u][c]];
        Rb += w * M.R;
        tb += w * M.t;
      }
      out.positions[u] = Rb * body.rest.positions[u] + tb;
      out.normals[u] = (Rb * body.rest.normals[u]).normalized();
    }
  });
}

}  // namespace telemesh::sim
