#include "telemesh/texture/texture.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include <fmt/format.h>
#include <Eigen/Dense>

#include "telemesh/texture/sampling.hpp"

namespace telemesh::texture {

Expected<TextureMode> ParseTextureMode(std::string_view name) {
  if (name == "none") return TextureMode::kNone;
  if (name == "vertex") return TextureMode::kVertex;
  if (name == "views") return TextureMode::kViews;
  if (name == "atlas") return TextureMode::kAtlas;
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("texture: '{}' is not one of vertex, views, atlas, none", name));
}

std::string_view TextureModeName(TextureMode mode) {
  switch (mode) {
    case TextureMode::kNone:
      return "none";
    case TextureMode::kVertex:
      return "vertex";
    case TextureMode::kViews:
      return "views";
    case TextureMode::kAtlas:
      return "atlas";
  }
  return "none";
}

namespace {

// EstimateViewGains with the visibility given: visible(i, k, pixel) says whether view k sees
// vertex i (SampleView's test) and, when it does, where in its colour image.
template <typename Visible>
std::vector<Eigen::Vector3f> GainsFrom(const TriangleMesh& mesh, std::span<const ColorView> views,
                                       Visible&& visible, TextureScratch& scratch) {
  const std::size_t nc = views.size();
  std::vector<Eigen::Vector3f> gains(nc, Eigen::Vector3f::Ones());
  if (nc < 2 || mesh.normals.size() != mesh.positions.size()) return gains;
  // Per pair (a < b): log(colour_a / colour_b) per sample and channel.
  std::vector<std::vector<Eigen::Vector3f>>& ratios = scratch.ratios;
  ratios.resize(nc * nc);
  for (auto& r : ratios) r.clear();
  // Vertices two views both see (serial: 20k samples, of which only the shared ones are read).
  const std::size_t step = std::max<std::size_t>(1, mesh.positions.size() / 20000);
  std::array<Eigen::Vector3f, 256> rgb;
  std::array<std::uint8_t, 256> vis{};
  Eigen::Vector2d px;
  for (std::size_t i = 0; i < mesh.positions.size(); i += step) {
    std::size_t n_vis = 0;
    for (std::size_t k = 0; k < nc; ++k) {
      vis[k] = visible(i, k, px);
      if (!vis[k]) continue;
      ++n_vis;
      rgb[k] =
          SampleBilinear(*views[k].color, static_cast<float>(px.x()), static_cast<float>(px.y()));
    }
    if (n_vis < 2) continue;
    for (std::size_t a = 0; a < nc; ++a)
      for (std::size_t b = a + 1; b < nc; ++b) {
        if (!vis[a] || !vis[b]) continue;
        ratios[a * nc + b].push_back(
            ((rgb[a].array() + 1.0f) / (rgb[b].array() + 1.0f)).log().matrix());
      }
  }
  // Minimize sum_pairs n_ab (x_a - x_b + d_ab)^2 + mu sum_c x_c^2 per channel, x = log gain and
  // d_ab the median log ratio (robust to samples that hit the background at a silhouette): a
  // weighted graph Laplacian plus a small ridge that fixes the mean.
  double max_n = 0;
  for (const auto& r : ratios) max_n = std::max(max_n, static_cast<double>(r.size()));
  if (max_n < 50) return gains;
  std::vector<float>& channel = scratch.channel;
  for (int ch = 0; ch < 3; ++ch) {
    const auto n_c = static_cast<Eigen::Index>(nc);
    Eigen::MatrixXd L = Eigen::MatrixXd::Identity(n_c, n_c) * (1e-3 * max_n);
    Eigen::VectorXd r = Eigen::VectorXd::Zero(n_c);
    for (std::size_t a = 0; a < nc; ++a)
      for (std::size_t c = a + 1; c < nc; ++c) {
        const auto& samples = ratios[a * nc + c];
        if (samples.size() < 50) continue;
        channel.clear();
        for (const Eigen::Vector3f& s : samples) channel.push_back(s[ch]);
        const auto mid = channel.begin() + static_cast<std::ptrdiff_t>(channel.size() / 2);
        std::nth_element(channel.begin(), mid, channel.end());
        const double d = *mid;
        const auto n = static_cast<double>(samples.size());
        const auto ia = static_cast<Eigen::Index>(a), ic = static_cast<Eigen::Index>(c);
        L(ia, ia) += n;
        L(ic, ic) += n;
        L(ia, ic) -= n;
        L(ic, ia) -= n;
        r[ia] -= n * d;
        r[ic] += n * d;
      }
    const Eigen::VectorXd x = L.ldlt().solve(r);
    for (std::size_t k = 0; k < nc; ++k) {
      gains[k][ch] = static_cast<float>(std::exp(x[static_cast<Eigen::Index>(k)]));
    }
  }
  return gains;
}

}  // namespace

std::vector<Eigen::Vector3f> EstimateViewGains(const TriangleMesh& mesh,
                                               std::span<const ColorView> views,
                                               const VertexColorConfig& visibility,
                                               const Parallel& pool) {
  static_cast<void>(pool);  // serial: 20k samples take a few ms
  std::vector<detail::PreparedView> prep;
  detail::PrepareViews(views, prep);
  TextureScratch scratch;
  return GainsFrom(
      mesh, views,
      [&](std::size_t i, std::size_t k, Eigen::Vector2d& px) {
        const detail::ViewSample vs =
            detail::SampleView(views[k], prep[k], mesh.positions[i], mesh.normals[i], visibility);
        px = vs.pixel;
        return vs.visible;
      },
      scratch);
}

double SeamStep(const TriangleMesh& mesh, const ColorImage& texture) {
  if (texture.empty() || mesh.uvs.size() != mesh.positions.size() ||
      mesh.source_camera.size() != mesh.positions.size()) {
    return -1;
  }
  // Edges by their end positions: the two sides of a seam have their own (split) vertices.
  struct Key {
    std::array<float, 6> p;
    std::uint32_t t;
    bool operator<(const Key& o) const { return p != o.p ? p < o.p : t < o.t; }
  };
  std::vector<Key> keys;
  keys.reserve(3 * mesh.triangles.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Triangle& tri = mesh.triangles[t];
    for (std::size_t e = 0; e < 3; ++e) {
      Eigen::Vector3f a = mesh.positions[tri[e]], b = mesh.positions[tri[(e + 1) % 3]];
      if (std::lexicographical_compare(b.data(), b.data() + 3, a.data(), a.data() + 3)) {
        std::swap(a, b);
      }
      keys.push_back({{a.x(), a.y(), a.z(), b.x(), b.y(), b.z()}, static_cast<std::uint32_t>(t)});
    }
  }
  std::sort(keys.begin(), keys.end());
  const auto texel = [&](std::uint32_t t) {
    const Triangle& tri = mesh.triangles[t];
    const Eigen::Vector2f uv = (mesh.uvs[tri[0]] + mesh.uvs[tri[1]] + mesh.uvs[tri[2]]) / 3.0f;
    return SampleBilinear(texture, uv.x() * static_cast<float>(texture.width()) - 0.5f,
                          uv.y() * static_cast<float>(texture.height()) - 0.5f);
  };
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (std::size_t i = 0; i + 1 < keys.size(); ++i) {
    if (keys[i].p != keys[i + 1].p) continue;
    std::uint32_t t1 = keys[i].t, t2 = keys[i + 1].t;
    const std::uint8_t c1 = mesh.source_camera[mesh.triangles[t1][0]];
    const std::uint8_t c2 = mesh.source_camera[mesh.triangles[t2][0]];
    if (c1 == c2) continue;
    if (c1 > c2) std::swap(t1, t2);  // from the lower camera index to the higher
    sum += (texel(t1) - texel(t2)).cast<double>();
    ++n;
  }
  return n > 0 ? (sum / static_cast<double>(n)).cwiseAbs().mean() : -1;
}

TextureResult ApplyTexture(TriangleMesh& mesh, std::span<const ColorView> views,
                           const TextureConfig& config, const VertexColorConfig& visibility,
                           const TileLayout& layout, const Parallel& pool, ColorImage& image,
                           TextureScratch& scratch) {
  TextureResult out;
  // Only the views mode keeps track of what it left in `image` (ViewTextureScratch::last_texture).
  if (config.mode != TextureMode::kViews) scratch.views.last_texture = nullptr;
  if (config.mode == TextureMode::kNone || views.empty() || mesh.empty()) {
    image.Resize(0, 0);
    return out;
  }
  if (mesh.normals.size() != mesh.positions.size()) mesh.ComputeVertexNormals();
  std::vector<ColorView>& corrected = scratch.corrected;
  corrected.assign(views.begin(), views.end());
  if (config.mode == TextureMode::kViews) {
    // One visibility pass serves the gains and the best-view choice.
    std::vector<detail::PreparedView> prep;
    detail::PrepareViews(views, prep);
    const std::vector<std::uint8_t>& seen = scratch.views.seen;
    detail::ComputeVisibility(mesh, views, prep, visibility, pool, scratch.views.seen);
    if (config.gain_correction) {
      const std::size_t nc = views.size();
      out.gains = GainsFrom(
          mesh, views,
          [&](std::size_t i, std::size_t k, Eigen::Vector2d& px) {
            if (seen[i * nc + k] != 1) return false;
            // SampleView's pixel.
            const Eigen::Vector3f pc = prep[k].T_color_world * mesh.positions[i];
            px = views[k].color_camera->Project(pc.cast<double>());
            return true;
          },
          scratch);
      for (std::size_t k = 0; k < corrected.size(); ++k) corrected[k].gain = out.gains[k];
    }
    out.views = detail::TextureFromVisibility(mesh, corrected, prep, layout, visibility, pool,
                                              image, scratch.views);
    out.mode = TextureMode::kViews;
    return out;
  }
  if (config.mode == TextureMode::kAtlas && config.gain_correction) {
    out.gains = EstimateViewGains(mesh, views, visibility, pool);
    for (std::size_t k = 0; k < corrected.size(); ++k) corrected[k].gain = out.gains[k];
  }
  if (config.mode == TextureMode::kAtlas) {
    auto baked = BakeAtlas(mesh, corrected, visibility, config.atlas, pool, image);
    if (baked) {
      out.atlas = *baked;
      out.mode = TextureMode::kAtlas;
      return out;
    }
    out.warning = fmt::format("{}; per-vertex colour instead", baked.error().message);
  }
  image.Resize(0, 0);
  ColorVertices(mesh, views, visibility, pool);
  out.mode = TextureMode::kVertex;
  return out;
}

TextureResult ApplyTexture(TriangleMesh& mesh, std::span<const ColorView> views,
                           const TextureConfig& config, const VertexColorConfig& visibility,
                           const TileLayout& layout, const Parallel& pool, ColorImage& image) {
  TextureScratch scratch;
  return ApplyTexture(mesh, views, config, visibility, layout, pool, image, scratch);
}

}  // namespace telemesh::texture
