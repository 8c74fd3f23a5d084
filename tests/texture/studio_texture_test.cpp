// The texture modes on one simulated studio frame (kinect-v2, front/back, noise on, native
// colour, tsdf 1 cm): receiver-side UVs equal the sender's, the GLB keeps the texture, and the
// textured mesh seen from a held-out camera looks like the simulator's image of that view.
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/eval/image_metrics.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/render.hpp"
#include "telemesh/sim/rig_preset.hpp"
#include "telemesh/sim/studio.hpp"
#include "telemesh/texture/render.hpp"

namespace telemesh::texture {
namespace {

class StudioTexture : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    pool_ = new Parallel(2);
    auto studio = sim::Studio::Create({}, *pool_);
    ASSERT_TRUE(studio.has_value()) << studio.error().message;
    studio_ = studio->release();
    set_ = new FrameSet;
    ASSERT_TRUE(studio_->Render(30, *pool_, *set_).has_value());
  }
  static void TearDownTestSuite() {
    delete set_;
    delete studio_;
    delete pool_;
  }
  static pipeline::CaptureResult Run(TextureMode mode, bool gains = true) {
    pipeline::CaptureConfig config;
    config.voxel_m = 0.01f;
    config.texture.mode = mode;
    config.texture.gain_correction = gains;
    pipeline::CapturePipeline pipe(studio_->rig(), config);
    return pipe.Process(*set_, *pool_);
  }
  // PSNR of the mesh rendered from a camera `deg` degrees round from the front one, against the
  // simulator's noise-free image, on the person's pixels the mesh covers; and that coverage.
  static std::pair<double, double> HeldOutPsnr(const pipeline::CaptureResult& r, double deg,
                                               int ss = 3) {
    const double a = deg * std::numbers::pi / 180.0;
    CameraModel cam;
    cam.intrinsics = PinholeIntrinsics::FromFov(960 * ss, 540 * ss, 84.0, 53.0);
    const Transform3d T = sim::LookAt({2.1 * std::sin(a), -2.1 * std::cos(a), 1.1}, {0, 0, 1.0});
    sim::ViewRenderer renderer;
    sim::DepthView depth;
    ColorImage truth, rendered;
    MaskImage covered;
    renderer.RenderDepth(studio_->scene().geometry, cam, T, *pool_, depth);
    renderer.RenderColor(studio_->scene().geometry, cam, T, sim::Lighting{}, 0.0f, 0, *pool_,
                         truth);
    RenderMesh(r.mesh, &r.texture, cam.intrinsics, T, rendered, covered);
    std::size_t person = 0, both = 0;
    for (std::size_t p = 0; p < covered.size(); ++p) {
      const bool is_person = depth.labels.data()[p] != kBodyIndexNone;
      person += is_person;
      covered.data()[p] = is_person && covered.data()[p] != 0 ? 255 : 0;
      both += covered.data()[p] != 0;
    }
    ColorImage ra, rb;
    MaskImage m;
    eval::BoxDownsample(rendered.view(), ss, ra);
    eval::BoxDownsample(truth.view(), ss, rb);
    eval::BoxDownsampleMask(covered.view(), ss, m);
    auto db = eval::Psnr(ra.view(), rb.view(), m.view());
    EXPECT_TRUE(db.has_value());
    return {db.value_or(0.0),
            static_cast<double>(both) / static_cast<double>(std::max<std::size_t>(person, 1))};
  }
  static Parallel* pool_;
  static sim::Studio* studio_;
  static FrameSet* set_;
};
Parallel* StudioTexture::pool_ = nullptr;
sim::Studio* StudioTexture::studio_ = nullptr;
FrameSet* StudioTexture::set_ = nullptr;

TEST_F(StudioTexture, ReceiverUvsEqualSenderUvs) {
  const pipeline::CaptureResult r = Run(TextureMode::kViews);
  ASSERT_FALSE(r.mesh.empty());
  ASSERT_EQ(r.texturing.mode, TextureMode::kViews);
  ASSERT_EQ(r.mesh.uvs.size(), r.mesh.positions.size());
  // Both cameras texture part of the person.
  EXPECT_GT(r.texturing.views.triangles_per_camera[0], r.mesh.num_triangles() / 5);
  EXPECT_GT(r.texturing.views.triangles_per_camera[1], r.mesh.num_triangles() / 5);
  EXPECT_LT(r.texturing.views.vertices_added, r.mesh.num_vertices() / 10);
  // The receiver has the mesh with its camera indices and the rig as rig.json carries it.
  TriangleMesh received = r.mesh;
  received.uvs.clear();
  auto rig = io::ParseRigJson(io::RigToJson(studio_->rig()));
  ASSERT_TRUE(rig.has_value()) << rig.error().message;
  ASSERT_TRUE(ComputeReceiverUvs(received, UvCamerasFromRig(*rig)).has_value());
  ASSERT_EQ(received.uvs.size(), r.mesh.uvs.size());
  float worst = 0;
  for (std::size_t i = 0; i < received.uvs.size(); ++i) {
    worst = std::max(worst, (received.uvs[i] - r.mesh.uvs[i]).cwiseAbs().maxCoeff());
  }
  EXPECT_LE(worst, 1e-5f);
  // And the tiled texture is as large as the receiver's layout says.
  std::vector<PinholeIntrinsics> sizes;
  for (const SensorCalibration& s : rig->sensors) sizes.push_back(s.color_camera.intrinsics);
  const TileLayout layout = MakeTileLayout(sizes);
  EXPECT_EQ(r.texture.width(), layout.width());
  EXPECT_EQ(r.texture.height(), layout.height());
}

TEST_F(StudioTexture, GlbKeepsTheAtlasAndUvs) {
  const pipeline::CaptureResult r = Run(TextureMode::kAtlas);
  ASSERT_EQ(r.texturing.mode, TextureMode::kAtlas) << r.texturing.warning;
  ASSERT_EQ(r.texture.width(), 2048);
  telemesh::testing::ScratchDir tmp;
  const auto path = tmp.path() / "atlas.glb";
  ASSERT_TRUE(io::WriteGlb(path, r.mesh, &r.texture).has_value());
  auto back = io::ReadGlb(path);
  ASSERT_TRUE(back.has_value()) << back.error().message;
  EXPECT_TRUE(back->texture == r.texture);
  ASSERT_EQ(back->mesh.uvs.size(), r.mesh.uvs.size());
  EXPECT_EQ(back->mesh.triangles, r.mesh.triangles);
  for (std::size_t i = 0; i < r.mesh.uvs.size(); ++i) {
    ASSERT_EQ(back->mesh.uvs[i], r.mesh.uvs[i]) << i;
  }
}

TEST_F(StudioTexture, HeldOutViewsLookLikeTheScene) {
  const pipeline::CaptureResult vertex = Run(TextureMode::kVertex);
  const pipeline::CaptureResult views = Run(TextureMode::kViews);
  const pipeline::CaptureResult atlas = Run(TextureMode::kAtlas);
  for (const double deg : {45.0, 90.0}) {
    const auto [pv, cover] = HeldOutPsnr(vertex, deg);
    const auto [pw, cover_w] = HeldOutPsnr(views, deg);
    const auto [pa, cover_a] = HeldOutPsnr(atlas, deg);
    std::printf(
        "held-out %g deg: PSNR vertex %.2f dB, views %.2f dB, atlas %.2f dB; coverage %.3f; "
        "texture ms %.1f %.1f %.1f\n",
        deg, pv, pw, pa, cover, vertex.times.texture_ms, views.times.texture_ms,
        atlas.times.texture_ms);
    // Measured here: 45 deg 21.5 / 23.1 / 23.1 dB, 90 deg (the seam, grazing for both cameras)
    // 20.2 / 20.7 / 20.8 dB; coverage 0.89 and 0.65.
    EXPECT_GT(cover, deg < 60 ? 0.85 : 0.55) << deg;
    EXPECT_NEAR(cover_a, cover, 0.01) << deg;  // same surface
    EXPECT_NEAR(cover_w, cover, 0.01) << deg;
    EXPECT_GT(pa, deg < 60 ? 22.0 : 19.5) << deg;
    EXPECT_GT(pw, deg < 60 ? 22.0 : 19.5) << deg;
    EXPECT_GT(pa, pv + 0.3) << deg;  // image texture beats per-vertex colour at 1 cm
  }
}

// Camera 1 as if its exposure and white balance differed (x 1.25, 1.1, 0.9).
void MismatchExposure(FrameSet& set) {
  for (RGBDFrame& f : set.frames) {
    if (f.sensor_id != 1) continue;
    for (Rgb8& p : f.color.pixels()) {
      p = {static_cast<std::uint8_t>(std::min(255.0f, std::round(p.r * 1.25f))),
           static_cast<std::uint8_t>(std::min(255.0f, std::round(p.g * 1.1f))),
           static_cast<std::uint8_t>(std::min(255.0f, std::round(p.b * 0.9f)))};
    }
  }
}

TEST_F(StudioTexture, GainsAreOnesWithoutSharedSurface) {
  // Front and back cameras share almost no surface: no estimate, no harm.
  FrameSet original = *set_;
  MismatchExposure(*set_);
  const pipeline::CaptureResult r = Run(TextureMode::kViews, true);
  *set_ = std::move(original);
  ASSERT_EQ(r.texturing.gains.size(), 2u);
  for (const Eigen::Vector3f& g : r.texturing.gains) {
    EXPECT_LT((g - Eigen::Vector3f::Ones()).cwiseAbs().maxCoeff(), 1e-6f);
  }
}

TEST(StudioTextureRing3, GainCorrectionRecoversAnExposureMismatch) {
  const Parallel pool(2);
  sim::StudioConfig config;
  config.rig = "ring3";
  auto studio = sim::Studio::Create(config, pool);
  ASSERT_TRUE(studio.has_value()) << studio.error().message;
  FrameSet set;
  ASSERT_TRUE((*studio)->Render(30, pool, set).has_value());
  MismatchExposure(set);
  const auto run = [&](TextureMode mode, bool gains) {
    pipeline::CaptureConfig c;
    c.voxel_m = 0.01f;
    c.texture.mode = mode;
    c.texture.gain_correction = gains;
    pipeline::CapturePipeline pipe((*studio)->rig(), c);
    return pipe.Process(set, pool);
  };
  const pipeline::CaptureResult plain = run(TextureMode::kViews, false);
  const pipeline::CaptureResult corrected = run(TextureMode::kViews, true);
  ASSERT_EQ(corrected.texturing.gains.size(), 3u);
  const Eigen::Vector3f ratio =
      corrected.texturing.gains[1].cwiseQuotient(corrected.texturing.gains[0]);
  const Eigen::Vector3f ratio2 =
      corrected.texturing.gains[2].cwiseQuotient(corrected.texturing.gains[0]);
  std::printf("ring3 gain ratios 1/0 %.3f %.3f %.3f, 2/0 %.3f %.3f %.3f\n", ratio.x(), ratio.y(),
              ratio.z(), ratio2.x(), ratio2.y(), ratio2.z());
  EXPECT_NEAR(ratio.x(), 1 / 1.25f, 0.04f);
  EXPECT_NEAR(ratio.y(), 1 / 1.1f, 0.04f);
  EXPECT_NEAR(ratio.z(), 1 / 0.9f, 0.04f);
  EXPECT_NEAR(ratio2.x(), 1.0f, 0.04f);
  // The seams between camera 1 and the others: their systematic step shrinks.
  const double step_plain = SeamStep(plain.mesh, plain.texture);
  const double step_corrected = SeamStep(corrected.mesh, corrected.texture);
  std::printf("ring3 seam bias: mismatched %.2f, with gains %.2f grey levels\n", step_plain,
              step_corrected);
  EXPECT_LT(step_corrected, step_plain);
}

}  // namespace
}  // namespace telemesh::texture
