// The studio's renderer: the project's triangle rasterizer (core/raster.hpp), banded over the pool,
// into a visibility buffer (triangle ids), then a resolve pass that intersects each pixel's exact
// ray with its triangle. Depth is therefore exact (z along the optical axis, to float precision)
// and every attribute is perspective-correct; lens distortion is handled by resolving each
// distorted pixel's ray (docs/simulator.md says why this beats ray tracing here).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/sim/scene.hpp"

namespace telemesh::sim {

// Per-pixel outputs of a depth view, all aligned with the depth camera's (distorted) pixels.
struct DepthView {
  DepthImageM depth;           // metres along the optical axis, 0 where nothing is hit
  BodyIndexImage labels;       // person id 0-5, or kBodyIndexNone
  Image<float> cos_incidence;  // |cos| of the angle between the pixel's ray and the surface normal
  Image<float> albedo;         // mean luminance of the surface's material (MaterialLuminance)
};

// Lighting of the colour views: fixed in the world, so that every camera sees the same (Lambertian)
// colours.
struct Lighting {
  Eigen::Vector3f key_dir{0.3f, -0.5f, 0.8f};  // towards the key light (normalized on use)
  float key = 0.62f;
  Eigen::Vector3f fill_dir{-0.4f, 0.6f, 0.45f};
  float fill = 0.22f;
  float ambient = 0.32f;
};

// One camera's renderer with its buffers. Keep one per camera and reuse it frame after frame: the
// ray table and every buffer are built on first use and reused (first touch of memory is expensive,
// docs/benchmarks.md). Thread-safety: one call at a time per object; it parallelizes internally on
// `pool`.
class ViewRenderer {
 public:
  // Depth, labels, incidence and albedo of `scene` seen by `camera` at pose T_world_cam.
  void RenderDepth(const SceneGeometry& scene, const CameraModel& camera,
                   const Transform3d& T_world_cam, const Parallel& pool, DepthView& out);
  // Shaded colour. Sensor noise: zero-mean with standard deviation `noise_dn` grey levels, drawn
  // from `noise_key`.
  void RenderColor(const SceneGeometry& scene, const CameraModel& camera,
                   const Transform3d& T_world_cam, const Lighting& lighting, float noise_dn,
                   std::uint64_t noise_key, const Parallel& pool, ColorImage& out);
  // Shaded colour of the view rendered last (by RenderDepth or RenderColor, on the same scene
  // state): colour registered to depth without rasterizing again. While the camera pose, lighting
  // and scene stay the same, the shading of static triangles is reused from the previous frame
  // (exactly: colours are kept in the same 1/64 fixed point either way, so the output does not
  // depend on what was rendered before).
  void ShadeColor(const SceneGeometry& scene, const Lighting& lighting, float noise_dn,
                  std::uint64_t noise_key, const Parallel& pool, ColorImage& out);

  // Triangles the last render transformed and set up: all of them, unless the scene is chunked
  // (then those of the chunks in view).
  std::size_t triangles_set_up() const { return triangles_set_up_; }

 private:
  void Prepare(const CameraModel& camera);
  void Rasterize(const SceneGeometry& scene, const Transform3d& T_world_cam, const Parallel& pool);
  void EnsureAdjacency(const SceneGeometry& scene);
  // Whether the box may reach into the view window [lo, hi] (normalized image coordinates).
  static bool ChunkInView(const Aabb& bounds, const Transform3f& T_cam_world,
                          const Eigen::Vector2f& lo, const Eigen::Vector2f& hi);
  // The window each cell is seen through (cell_window_), by portal traversal from the camera's
  // cell; false when the camera is in no cell (then only the view's bounds cull).
  bool CellWindows(const SceneGeometry& scene, const Transform3f& T_cam_world);

  // Camera the buffers were built for.
  CameraModel camera_;
  bool prepared_ = false;
  std::vector<Eigen::Vector2f> rays_;          // undistorted normalized coordinates per pixel
  std::vector<float> ray_inv_norm_;            // 1 / |(rx, ry, 1)| per pixel
  Eigen::Vector2f ray_lo_, ray_hi_;            // bounds of the rays (widened), for culling chunks
  std::vector<std::uint32_t> visible_chunks_;  // of the last Rasterize
  std::size_t triangles_set_up_ = 0;
  std::vector<Eigen::Vector4f> cell_window_;  // per cell: lo.x, lo.y, hi.x, hi.y (empty: unseen)
  // The visibility grid is the image: vertices are projected with the lens distortion and triangles
  // drawn with straight edges (exact for undistorted cameras, a sub-pixel approximation of the
  // curved edges otherwise; the resolve pass then checks each pixel's exact ray against its
  // triangle).
  int grid_w_ = 0, grid_h_ = 0;
  struct LensF {
    bool on = false;
    float k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0, k4 = 0, k5 = 0, k6 = 0;
    float r2_max = 0;
    Eigen::Vector2f Apply(float x, float y) const;
  };
  LensF lens_;
  std::vector<Eigen::Vector3f> cam_;  // vertices in camera coordinates
  std::vector<Eigen::Vector3f>
      proj_;  // (u, v, 1/z) on the grid; 1/z <= 0 when behind the near plane
  std::vector<std::int32_t>
      tri_y_;  // per triangle: first row (-1 culled, -2 between pixel centres), last row
  std::vector<std::uint8_t> big_;  // per drawn triangle: larger than 8 px on screen
  std::vector<Eigen::Vector4f>
      planes_;  // per drawn triangle: unit normal n and n . v0 in camera coordinates
  std::vector<Eigen::Vector4f>
      bary_;  // per drawn triangle, two rows: b_k = t (U_k . ray) - c_k, k = 1, 2
  std::vector<std::vector<std::uint32_t>>
      bins_;                        // per band of rows: triangles overlapping it, in index order
  std::vector<float> zbuf_;         // 1/z of the nearest surface, 0 = nothing
  std::vector<std::uint32_t> ids_;  // triangle id, or kNone
  Transform3d raster_T_world_cam_;  // pose of the last Rasterize
  // Visibility of the static triangles alone, for the pose static_T_ (reused while the camera stays
  // put).
  std::vector<float> static_zbuf_;
  std::vector<std::uint32_t> static_ids_;
  Transform3d static_T_;
  const void* static_scene_ = nullptr;
  std::size_t static_count_ = 0;
  bool static_valid_ = false;
  // Shading cache of static triangles, per output pixel: the triangle and its colour before noise
  // (x64).
  std::vector<std::uint32_t> color_cache_id_;
  std::vector<std::array<std::uint16_t, 3>> color_cache_;
  Transform3d color_cache_T_;
  Lighting color_cache_lighting_;
  const void* color_cache_scene_ = nullptr;
  bool color_cache_valid_ = false;
  // Colour noise in 1/64 grey levels for each 16-bit hash value, triangular with standard deviation
  // noise_table_dn_ (rebuilt when the noise level changes).
  std::vector<std::int16_t> noise_table_;
  float noise_table_dn_ = -1.0f;
  // Triangles around each vertex (CSR), for distorted pixels whose triangle no grid sample saw.
  std::vector<std::uint32_t> vertex_tri_start_, vertex_tris_;
  std::size_t adjacency_triangles_ = 0;
};

}  // namespace telemesh::sim
