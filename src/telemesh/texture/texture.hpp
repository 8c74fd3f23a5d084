// The texture step of the capture pipeline, one call per frame: per-vertex colour (`vertex`), the
// cameras' images with per-triangle best-view UVs (`views`, view_texture.hpp), a baked atlas
// (`atlas`, atlas.hpp) or nothing (`none`). Seam blending for the image modes: each camera's
// colour is corrected by a per-channel gain estimated on the surface points two cameras both see
// (real cameras differ in exposure and white balance; the atlas also blends views per texel).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/texture/atlas.hpp"
#include "telemesh/texture/vertex_color.hpp"
#include "telemesh/texture/view_texture.hpp"

namespace telemesh::texture {

enum class TextureMode : std::uint8_t { kNone, kVertex, kViews, kAtlas };
// "none", "vertex", "views", "atlas"; kInvalidArgument naming the choices otherwise.
Expected<TextureMode> ParseTextureMode(std::string_view name);
std::string_view TextureModeName(TextureMode mode);

struct TextureConfig {
  TextureMode mode = TextureMode::kVertex;
  bool gain_correction = true;  // views and atlas: per-camera gains (EstimateViewGains)
  AtlasConfig atlas;
};

// Per-channel gain of each view (mean 0 in log) that best equalizes the views' colours on the
// vertices two views both see (visible by the depth test): least squares on the median log ratio
// of each pair's colours, over pairs with at least 50 shared vertices; ones where no pair has
// (a front/back rig shares almost nothing; estimates from its seams, tried first, were biased by
// samples that hit the background and made matched cameras worse).
std::vector<Eigen::Vector3f> EstimateViewGains(const TriangleMesh& mesh,
                                               std::span<const ColorView> views,
                                               const VertexColorConfig& visibility,
                                               const Parallel& pool);

// How much the seams of the views mode show as a systematic colour jump (what an exposure or white
// balance difference makes): over every edge where the camera changes, the colour of the triangle
// on the lower camera's side minus the other's (each sampled from `texture` at its centroid),
// averaged per channel; returns the mean over RGB of its absolute value, in grey levels. Texture
// detail and misregistration average out; -1 when the mesh has no seams or no views texture.
double SeamStep(const TriangleMesh& mesh, const ColorImage& texture);

// Buffers ApplyTexture reuses from call to call (one per caller, e.g. the capture pipeline).
struct TextureScratch {
  ViewTextureScratch views;
  std::vector<std::vector<Eigen::Vector3f>> ratios;  // gains: per pair of views, log ratios
  std::vector<float> channel;
  std::vector<ColorView> corrected;  // the views with their gains
};

struct TextureResult {
  TextureMode mode = TextureMode::kNone;  // what was done (atlas falls back to vertex on error)
  std::vector<Eigen::Vector3f> gains;     // per view, when gain correction ran
  ViewTextureStats views;
  AtlasStats atlas;
  std::string warning;  // why the atlas fell back, or empty
};

// Textures `mesh` from `views` in `config.mode`; `image` receives the texture for views / atlas
// (emptied otherwise, keeping its allocation). `layout` is the rig's tile layout (views mode;
// empty = from the views). In views mode the gains are estimated on the visibility the best-view
// choice computes anyway (the same gains as EstimateViewGains).
TextureResult ApplyTexture(TriangleMesh& mesh, std::span<const ColorView> views,
                           const TextureConfig& config, const VertexColorConfig& visibility,
                           const TileLayout& layout, const Parallel& pool, ColorImage& image,
                           TextureScratch& scratch);
// The same with buffers of its own.
TextureResult ApplyTexture(TriangleMesh& mesh, std::span<const ColorView> views,
                           const TextureConfig& config, const VertexColorConfig& visibility,
                           const TileLayout& layout, const Parallel& pool, ColorImage& image);

}  // namespace telemesh::texture
