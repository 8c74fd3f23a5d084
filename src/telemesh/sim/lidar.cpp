#include "telemesh/sim/lidar.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/sim/body.hpp"
#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Vector3f;

constexpr float kDegToRad = std::numbers::pi_v<float> / 180.0f;

}  // namespace

Expected<LidarModel> LidarModelByName(std::string_view name) {
  if (name != "hdl-32e") {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("lidar: '{}' is not a Lidar model (hdl-32e)", name));
  }
  LidarModel m;
  // Velodyne HDL-32E user manual: 32 lasers from -30.67 to +10.67 degrees in 1.33 degree steps; the
  // lasers fire interleaved (laser 0 at -30.67, laser 1 at -9.33, laser 2 at -29.33, ...).
  m.elevation_deg.resize(32);
  for (int r = 0; r < 32; ++r) {
    m.elevation_deg[static_cast<std::size_t>(r)] =
        -30.67f + static_cast<float>(r) * (41.34f / 31.0f);
  }
  m.fire_order.resize(32);
  for (int k = 0; k < 32; ++k)
    m.fire_order[static_cast<std::size_t>(k)] =
        static_cast<std::uint8_t>(k % 2 == 0 ? k / 2 : 16 + k / 2);
  return m;
}

void CastRevolution(const LidarModel& model, const SceneGeometry& scene, const TriangleBvh& bvh,
                    std::span<const Transform3d> T_world_lidar, const LidarNoise& noise,
                    std::uint64_t noise_key, const Parallel& pool, io::LidarScan& out,
                    LidarTruth* truth) {
  const std::size_t beams = model.elevation_deg.size();
  const std::size_t steps =
      std::min(static_cast<std::size_t>(model.azimuth_steps), T_world_lidar.size());
  const std::size_t slots = steps * beams;
  out.cloud.positions.resize(slots);
  out.cloud.normals.clear();
  out.cloud.colors.clear();
  out.cloud.labels.resize(slots);
  out.intensity.resize(slots);
  out.ring.resize(slots);
  out.azimuth_deg.resize(slots);
  out.time_s.resize(slots);
  if (truth != nullptr) {
    truth->triangle.resize(slots);
    truth->range_m.resize(slots);
  }
  // Per-beam direction factors (cos and sin of the elevation).
  std::array<float, 64> ce{}, se{};
  for (std::size_t r = 0; r < beams && r < 64; ++r) {
    ce[r] = std::cos(model.elevation_deg[r] * kDegToRad);
    se[r] = std::sin(model.elevation_deg[r] * kDegToRad);
  }
  const float max_r = model.max_range_m, min_r = model.min_range_m;
  pool.For(0, static_cast<std::int64_t>(steps), 16, [&](std::int64_t s0, std::int64_t s1) {
    for (auto s = static_cast<std::size_t>(s0); s < static_cast<std::size_t>(s1); ++s) {
      const Transform3f T = T_world_lidar[s].cast<float>();
      const float az_deg = 360.0f * static_cast<float>(s) / static_cast<float>(model.azimuth_steps);
      const float ca = std::cos(az_deg * kDegToRad), sa = std::sin(az_deg * kDegToRad);
      for (std::size_t k = 0; k < beams; ++k) {
        const std::size_t ring = model.fire_order.size() == beams ? model.fire_order[k] : k;
        const std::size_t slot = s * beams + k;
        const Vector3f d(ce[ring] * ca, ce[ring] * sa, se[ring]);
        const Vector3f dir_w = T.R * d;
        const RayHit hit = bvh.Intersect(T.t, dir_w, min_r, max_r);
        out.time_s[slot] = -1.0f;  // no return unless set below
        if (!hit.hit()) continue;
        const Triangle& tri = scene.triangles[hit.triangle];
        const Vector3f& p0 = scene.positions[tri[0]];
        const Vector3f n =
            (scene.positions[tri[1]] - p0).cross(scene.positions[tri[2]] - p0).normalized();
        const float cos_inc = std::abs(n.dot(dir_w));
        const float b0 = 1.0f - hit.b1 - hit.b2;
        const Vector3f tex = b0 * scene.texture[tri[0]] + hit.b1 * scene.texture[tri[1]] +
                             hit.b2 * scene.texture[tri[2]];
        const Vector3f albedo =
            Albedo(scene.materials[hit.triangle], tex, scene.styles[hit.triangle]);
        const float reflectance = std::clamp(
            0.2126f * albedo.x() + 0.7152f * albedo.y() + 0.0722f * albedo.z(), 0.0f, 1.0f);
        const std::uint64_t h =
            Mix64(noise_key ^ (static_cast<std::uint64_t>(slot) * 0x9E3779B97F4A7C15ull));
        if (noise.dropouts) {
          const float received = reflectance * cos_inc * (max_r / hit.t) * (max_r / hit.t);
          if (received < model.detect_reflectance) continue;
          if (Uniform01(Mix64(h ^ 0x5EEDull)) < model.dropout) continue;
        }
        const float r = noise.range ? hit.t + model.range_sigma_m * Gauss(h) : hit.t;
        out.cloud.positions[slot] = d * r;
        out.cloud.labels[slot] = scene.labels[hit.triangle];
        out.intensity[slot] =
            std::round(std::min(255.0f, 255.0f * reflectance * (0.3f + 0.7f * cos_inc)));
        out.ring[slot] = static_cast<std::uint8_t>(ring);
        out.azimuth_deg[slot] = az_deg;
        out.time_s[slot] = static_cast<float>(static_cast<double>(s) * model.cycle_s +
                                              static_cast<double>(k) * model.laser_gap_s);
        if (truth != nullptr) {
          truth->triangle[slot] = hit.triangle;
          truth->range_m[slot] = hit.t;
        }
      }
    }
  });
  // Keep the returns, in firing order.
  std::size_t m = 0;
  for (std::size_t i = 0; i < slots; ++i) {
    if (out.time_s[i] < 0.0f) continue;
    out.cloud.positions[m] = out.cloud.positions[i];
    out.cloud.labels[m] = out.cloud.labels[i];
    out.intensity[m] = out.intensity[i];
    out.ring[m] = out.ring[i];
    out.azimuth_deg[m] = out.azimuth_deg[i];
    out.time_s[m] = out.time_s[i];
    if (truth != nullptr) {
      truth->triangle[m] = truth->triangle[i];
      truth->range_m[m] = truth->range_m[i];
    }
    ++m;
  }
  out.cloud.positions.resize(m);
  out.cloud.labels.resize(m);
  out.intensity.resize(m);
  out.ring.resize(m);
  out.azimuth_deg.resize(m);
  out.time_s.resize(m);
  if (truth != nullptr) {
    truth->triangle.resize(m);
    truth->range_m.resize(m);
  }
}

}  // namespace telemesh::sim
