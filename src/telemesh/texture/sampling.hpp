// Internal to the texture stage: one view's sample of a surface point, with the visibility test and
// the weights of per-vertex colour, shared by every texture mode so that vertex colours, the
// best-view choice and the baked atlas agree on who sees what.
#pragma once

#include <algorithm>
#include <cmath>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/texture/vertex_color.hpp"
#include "telemesh/texture/view_texture.hpp"

namespace telemesh::texture::detail {

struct PreparedView {
  Transform3f T_color_world, T_depth_world;
  Eigen::Vector3f centre;  // colour camera centre in the world
  PinholeF depth_k;
};
void PrepareViews(std::span<const ColorView> views, std::vector<PreparedView>& out);

struct ViewSample {
  Eigen::Vector2d pixel{0, 0};  // in the colour image (valid when in_image)
  float weight = 0;             // cos^power / dist^2, cos clamped at 0
  bool in_image = false;        // in front of the camera and inside its colour image
  bool visible = false;         // in_image, cos >= min_cos and the depth test passes
};
ViewSample SampleView(const ColorView& view, const PreparedView& prep, const Eigen::Vector3f& p,
                      const Eigen::Vector3f& n, const VertexColorConfig& config);

// Weighted blend of every view that sees (p, n), gains applied. Returns true when some view saw
// it; otherwise `rgb` is the blend of the views it projects into regardless of visibility, or grey.
bool BlendColor(std::span<const ColorView> views, std::span<const PreparedView> prep,
                const Eigen::Vector3f& p, const Eigen::Vector3f& n, const VertexColorConfig& config,
                Eigen::Vector3f& rgb);

// Per vertex i and view k, seen[i * nc + k] = 1 when SampleView finds it visible, 2 when it is only
// inside the image, 0 otherwise (resized to nv * nc). Parallel over vertices.
void ComputeVisibility(const TriangleMesh& mesh, std::span<const ColorView> views,
                       std::span<const PreparedView> prep, const VertexColorConfig& config,
                       const Parallel& pool, std::vector<std::uint8_t>& seen);

// Seed 000 §2.5: each triangle's camera (scratch.choice, index into `views`), the one that sees all
// three corners (scratch.seen, from ComputeVisibility) with the best cos^power / dist^2 of the
// face normal at the centroid; a triangle no camera sees whole takes the best camera all three
// corners project into (or 0). With config.seam_weight > 0 the choice is then smoothed
// (SmoothViewChoice). Returns the number of triangles some camera sees whole.
std::size_t ChooseViews(const TriangleMesh& mesh, std::span<const PreparedView> prep,
                        const VertexColorConfig& config, const Parallel& pool,
                        ViewTextureScratch& scratch);
// The smoothing step of ChooseViews (config.seam_weight > 0): `scores` holds, per triangle and
// view, the view's score where it sees all three corners and <= 0 elsewhere.
void SmoothViewChoice(const TriangleMesh& mesh, std::span<const float> scores, std::size_t nc,
                      float seam_weight, std::vector<std::uint8_t>& choice,
                      ViewTextureScratch& scratch);

// TextureFromViews once scratch.seen holds ComputeVisibility of these views (and prep their
// PrepareViews): the choice, the split, the UVs and the cropped tiled texture.
ViewTextureStats TextureFromVisibility(TriangleMesh& mesh, std::span<const ColorView> views,
                                       std::span<const PreparedView> prep, const TileLayout& layout,
                                       const VertexColorConfig& config, const Parallel& pool,
                                       ColorImage& texture, ViewTextureScratch& scratch);

inline Rgb8 ToRgb8(const Eigen::Vector3f& c) {
  const auto q = [](float x) {
    return static_cast<std::uint8_t>(std::lround(std::clamp(x, 0.0f, 255.0f)));
  };
  return {q(c.x()), q(c.y()), q(c.z())};
}

}  // namespace telemesh::texture::detail
