// The cropped tiled texture of the views mode on simulated studio frames (kinect-v2, noise on,
// native colour, tsdf 1 cm): it samples exactly like the full tiled images with their gains, is
// black outside the crops, does not depend on what the reused buffers held, and the gains that
// ApplyTexture estimates on its own visibility pass are EstimateViewGains'.
#include <memory>
#include <random>

#include <gtest/gtest.h>

#include "telemesh/pipeline/capture.hpp"
#include "telemesh/pipeline/internal/capture_access.hpp"
#include "telemesh/sim/studio.hpp"
#include "telemesh/texture/texture.hpp"

namespace telemesh::texture {
namespace {

// An untextured studio mesh and the views the pipeline would texture it from.
struct StudioFrame {
  FrameSet set;
  TriangleMesh mesh;
  std::vector<DepthImage> depth;
  std::vector<ColorView> views;
  TileLayout layout;
};

class StudioCrop : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    pool_ = new Parallel(2);
    for (const char* rig : {"front-back", "ring3"}) {
      sim::StudioConfig config;
      config.rig = rig;
      auto studio = sim::Studio::Create(config, *pool_);
      ASSERT_TRUE(studio.has_value()) << studio.error().message;
      rigs_.push_back((*studio)->rig());
      for (const std::int64_t index : {30, 40}) {
        auto f = std::make_unique<StudioFrame>();
        ASSERT_TRUE((*studio)->Render(index, *pool_, f->set).has_value());
        pipeline::CaptureConfig c;
        c.voxel_m = 0.01f;
        c.texture.mode = TextureMode::kNone;
        pipeline::CapturePipeline pipe(rigs_.back(), c);
        f->mesh = pipe.Process(f->set, *pool_).mesh;
        ASSERT_FALSE(f->mesh.empty());
        const Rig& r = rigs_.back();
        f->depth.resize(r.size());
        for (const RGBDFrame& fr : f->set.frames)
          f->depth[fr.sensor_id] = pipeline::internal::LastInput(pipe, fr.sensor_id).depth;
        std::vector<PinholeIntrinsics> tiles;
        for (const RGBDFrame& fr : f->set.frames) {
          const SensorCalibration& cal = r.sensors[fr.sensor_id];
          f->views.push_back(
              {.color = &fr.color,
               .color_camera = &cal.color_camera,
               .T_world_color = cal.T_rig_depth * cal.T_color_depth.Inverse(),
               .depth = &f->depth[fr.sensor_id],
               .depth_intrinsics = pipeline::internal::LastInput(pipe, fr.sensor_id).intrinsics,
               .T_world_depth = cal.T_rig_depth,
               .camera_index = static_cast<std::uint8_t>(fr.sensor_id)});
        }
        for (const SensorCalibration& s : r.sensors) tiles.push_back(s.color_camera.intrinsics);
        f->layout = MakeTileLayout(tiles);
        frames_.push_back(std::move(f));
      }
    }
  }
  static void TearDownTestSuite() {
    frames_.clear();
    rigs_.clear();
    delete pool_;
  }
  static TextureConfig Views(bool gains = true) {
    TextureConfig c;
    c.mode = TextureMode::kViews;
    c.gain_correction = gains;
    return c;
  }
  static Parallel* pool_;
  static std::vector<Rig> rigs_;
  static std::vector<std::unique_ptr<StudioFrame>> frames_;  // front-back 30, 40, ring3 30, 40
};
Parallel* StudioCrop::pool_ = nullptr;
std::vector<Rig> StudioCrop::rigs_;
std::vector<std::unique_ptr<StudioFrame>> StudioCrop::frames_;

// Every camera's whole image through its gain, tiled: the texture before it was cropped.
ColorImage FullTiled(const StudioFrame& f, std::span<const Eigen::Vector3f> gains) {
  ColorImage full(f.layout.width(), f.layout.height());
  for (std::size_t k = 0; k < f.views.size(); ++k) {
    const ColorView& v = f.views[k];
    const int x0 = (v.camera_index % f.layout.columns) * f.layout.tile_width;
    const int y0 = (v.camera_index / f.layout.columns) * f.layout.tile_height;
    for (int y = 0; y < v.color->height(); ++y)
      for (int x = 0; x < v.color->width(); ++x) {
        const Rgb8 p = (*v.color)(x, y);
        const auto q = [&](std::uint8_t c, int ch) {
          return static_cast<std::uint8_t>(
              std::lround(std::clamp(static_cast<float>(c) * gains[k][ch], 0.0f, 255.0f)));
        };
        full(x0 + x, y0 + y) = {q(p.r, 0), q(p.g, 1), q(p.b, 2)};
      }
  }
  return full;
}

Eigen::Vector3f Texel(const ColorImage& img, const Eigen::Vector2f& uv) {
  return SampleBilinear(img, uv.x() * static_cast<float>(img.width()) - 0.5f,
                        uv.y() * static_cast<float>(img.height()) - 0.5f);
}

TEST_F(StudioCrop, CropSamplesLikeTheFullTiledImages) {
  for (const std::size_t i : {std::size_t{0}, std::size_t{2}}) {  // front-back, ring3
    const StudioFrame& f = *frames_[i];
    TriangleMesh mesh = f.mesh;
    ColorImage texture;
    const TextureResult r = ApplyTexture(mesh, f.views, Views(), {}, f.layout, *pool_, texture);
    ASSERT_EQ(r.mode, TextureMode::kViews);
    ASSERT_EQ(r.views.crops.size(), f.views.size());
    const ColorImage full = FullTiled(f, r.gains);
    // Each crop is a small part of its image, and the texture is black outside the crops.
    std::size_t cropped = 0;
    for (std::size_t k = 0; k < f.views.size(); ++k) {
      const TextureCrop& c = r.views.crops[k];
      EXPECT_EQ(c.camera, f.views[k].camera_index);
      ASSERT_FALSE(c.rect.empty()) << k;
      EXPECT_GE(c.rect.x0, 0);
      EXPECT_LE(c.rect.x1, f.views[k].color->width());
      EXPECT_LE(c.rect.y1, f.views[k].color->height());
      cropped += static_cast<std::size_t>(c.rect.width() * c.rect.height());
    }
    std::printf("%s: crops hold %.1f %% of the tiled texture\n", i == 0 ? "front-back" : "ring3",
                100.0 * static_cast<double>(cropped) / static_cast<double>(texture.size()));
    EXPECT_LT(cropped * 3, texture.size());
    std::size_t outside_not_black = 0, inside_differs = 0;
    for (int y = 0; y < texture.height(); ++y)
      for (int x = 0; x < texture.width(); ++x) {
        bool inside = false;
        for (const TextureCrop& c : r.views.crops) {
          const int tx = x - (c.camera % f.layout.columns) * f.layout.tile_width;
          const int ty = y - (c.camera / f.layout.columns) * f.layout.tile_height;
          inside =
              inside || (tx >= c.rect.x0 && tx < c.rect.x1 && ty >= c.rect.y0 && ty < c.rect.y1);
        }
        if (inside) {
          inside_differs += !(texture(x, y) == full(x, y));
        } else {
          outside_not_black += !(texture(x, y) == Rgb8{});
        }
      }
    EXPECT_EQ(outside_not_black, 0u);
    EXPECT_EQ(inside_differs, 0u);
    // Bilinear samples anywhere on the triangles: at the corners and at random points inside.
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u01(0.0f, 1.0f);
    std::size_t differ = 0, samples = 0;
    for (const Triangle& t : mesh.triangles) {
      for (int s = 0; s < 4; ++s) {
        float a = u01(rng), b = u01(rng);
        if (a + b > 1) {
          a = 1 - a;
          b = 1 - b;
        }
        if (s < 3) a = b = 0;
        const Eigen::Vector2f uv = s < 3 ? mesh.uvs[t[static_cast<std::size_t>(s)]]
                                         : Eigen::Vector2f((1 - a - b) * mesh.uvs[t[0]] +
                                                           a * mesh.uvs[t[1]] + b * mesh.uvs[t[2]]);
        differ += Texel(texture, uv) != Texel(full, uv);
        ++samples;
      }
    }
    EXPECT_GT(samples, 10000u);
    EXPECT_EQ(differ, 0u);
  }
}

TEST_F(StudioCrop, ReusedBuffersGiveTheSameTexture) {
  // One scratch and one texture image through four frames (two rigs, so the layout changes), each
  // against a fresh run: nothing of the previous frame's texture or buffers shows.
  TextureScratch scratch;
  ColorImage texture;
  for (const std::size_t i :
       {std::size_t{0}, std::size_t{1}, std::size_t{2}, std::size_t{3}, std::size_t{0}}) {
    const StudioFrame& f = *frames_[i];
    TriangleMesh reused = f.mesh, fresh = f.mesh;
    ColorImage fresh_texture;
    const TextureResult a =
        ApplyTexture(reused, f.views, Views(), {}, f.layout, *pool_, texture, scratch);
    const TextureResult b =
        ApplyTexture(fresh, f.views, Views(), {}, f.layout, *pool_, fresh_texture);
    EXPECT_TRUE(texture == fresh_texture) << i;
    EXPECT_EQ(reused.triangles, fresh.triangles) << i;
    EXPECT_EQ(reused.positions, fresh.positions) << i;
    EXPECT_EQ(reused.uvs, fresh.uvs) << i;
    EXPECT_EQ(reused.source_camera, fresh.source_camera) << i;
    EXPECT_EQ(a.gains, b.gains) << i;
    ASSERT_EQ(a.views.crops.size(), b.views.crops.size());
    for (std::size_t k = 0; k < a.views.crops.size(); ++k) {
      EXPECT_EQ(a.views.crops[k].rect, b.views.crops[k].rect);
    }
  }
}

TEST_F(StudioCrop, GainsAreEstimateViewGains) {
  for (const std::size_t i : {std::size_t{0}, std::size_t{2}, std::size_t{3}}) {
    const StudioFrame& f = *frames_[i];
    TriangleMesh mesh = f.mesh;
    const std::vector<Eigen::Vector3f> expected = EstimateViewGains(mesh, f.views, {}, *pool_);
    ColorImage texture;
    const TextureResult r = ApplyTexture(mesh, f.views, Views(), {}, f.layout, *pool_, texture);
    EXPECT_EQ(r.gains, expected) << i;
  }
  // ring3 shares enough surface for an estimate: the gains are not all ones there.
  const std::vector<Eigen::Vector3f> ring =
      EstimateViewGains(frames_[2]->mesh, frames_[2]->views, {}, *pool_);
  float off = 0;
  for (const Eigen::Vector3f& g : ring)
    off = std::max(off, (g - Eigen::Vector3f::Ones()).cwiseAbs().maxCoeff());
  EXPECT_GT(off, 1e-4f);
}

TEST_F(StudioCrop, ReceiverUvsEqualSenderUvsExactly) {
  for (std::size_t i = 0; i < frames_.size(); ++i) {
    const StudioFrame& f = *frames_[i];
    TriangleMesh mesh = f.mesh;
    ColorImage texture;
    ApplyTexture(mesh, f.views, Views(), {}, f.layout, *pool_, texture);
    TriangleMesh received = mesh;
    received.uvs.clear();
    ASSERT_TRUE(ComputeReceiverUvs(received, UvCamerasFromRig(rigs_[i / 2])).has_value());
    EXPECT_EQ(received.uvs, mesh.uvs) << i;
  }
}

}  // namespace
}  // namespace telemesh::texture
