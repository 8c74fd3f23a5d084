// bench telepresence, texture part: how close the textured mesh looks to the scene from
// a camera the capture did not use. The simulated studio (kinect-v2, front-back, noise on, wave,
// native colour) is reconstructed with tsdf at 1 cm and textured in every mode; each mesh is
// rendered from two held-out virtual cameras (45 and 90 degrees round from the front camera, the
// second looking straight at the front/back seam) and compared with the simulator's noise-free
// colour image of the same view, on the person's pixels the mesh covers (PSNR). Both are rendered
// at 3x the size and box-filtered down: point-sampled renders of the studio's fine procedural
// textures alias differently and cost 3 dB that no texture could win back. The same is done
// with camera 1's colour scaled by (1.25, 1.1, 0.9), as a camera with another exposure and white
// balance would see it, to show what the per-camera gain correction buys; and all of it again on
// the ring3 rig.
#include <cmath>
#include <memory>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/eval/image_metrics.hpp"
#include "telemesh/harness/internal/telepresence.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/render.hpp"
#include "telemesh/sim/rig_preset.hpp"
#include "telemesh/sim/studio.hpp"
#include "telemesh/texture/render.hpp"

namespace telemesh::harness {
namespace {

constexpr int kSuper = 3;  // supersampling of the held-out renders

struct HeldOut {
  std::string name;
  CameraModel camera;
  Transform3d T_world_cam;
  ColorImage color;  // the simulator's view, no noise
  MaskImage person;  // 255 on the person's pixels
};

struct Variant {
  std::string name;
  texture::TextureMode mode;
  bool gains;
  float seam_weight = texture::VertexColorConfig{}.seam_weight;
};

// Camera 1 as if its exposure and white balance differed from camera 0's.
void MismatchExposure(FrameSet& set) {
  for (RGBDFrame& f : set.frames) {
    if (f.sensor_id != 1) continue;
    const float g[3] = {1.25f, 1.1f, 0.9f};
    for (Rgb8& p : f.color.pixels()) {
      p = {static_cast<std::uint8_t>(std::min(255.0f, std::round(p.r * g[0]))),
           static_cast<std::uint8_t>(std::min(255.0f, std::round(p.g * g[1]))),
           static_cast<std::uint8_t>(std::min(255.0f, std::round(p.b * g[2])))};
    }
  }
}

// Every variant on `rig`; cases are named <prefix>/10mm[/<view>] and <prefix>-exposure/...
Status RunRig(const SuiteContext& ctx, const std::string& rig, const std::string& prefix,
              BenchReport& report) {
  const Parallel& pool = ctx.pool;
  const int frames = ctx.options.quick ? 2 : 10;
  sim::StudioConfig config;  // kinect-v2, wave, noise on, native colour
  config.rig = rig;
  auto studio = sim::Studio::Create(config, pool);
  if (!studio) return Unexpected(studio.error());
  ctx.Info(
      fmt::format("bench telepresence: texture modes on {} studio frame sets ({})", frames, rig));

  std::vector<HeldOut> views;
  for (const double deg : {45.0, 90.0}) {
    const double a = deg * std::numbers::pi / 180.0;
    HeldOut h;
    h.name = fmt::format("heldout-{}deg", static_cast<int>(deg));
    h.camera.intrinsics = PinholeIntrinsics::FromFov(960 * kSuper, 540 * kSuper, 84.0, 53.0);
    h.T_world_cam = sim::LookAt({2.1 * std::sin(a), -2.1 * std::cos(a), 1.1}, {0, 0, 1.0});
    views.push_back(std::move(h));
  }
  const std::vector<Variant> variants = {{"vertex", texture::TextureMode::kVertex, false},
                                         {"views-nogain", texture::TextureMode::kViews, false},
                                         {"views", texture::TextureMode::kViews, true},
                                         // seed 000: each triangle its own best view
                                         {"views-noseam", texture::TextureMode::kViews, true, 0.0f},
                                         {"atlas-nogain", texture::TextureMode::kAtlas, false},
                                         {"atlas", texture::TextureMode::kAtlas, true}};
  std::vector<std::unique_ptr<pipeline::CapturePipeline>> pipes;
  for (const Variant& v : variants) {
    pipeline::CaptureConfig c;
    c.voxel_m = 0.01f;
    c.texture.mode = v.mode;
    c.texture.gain_correction = v.gains;
    c.vertex_color.seam_weight = v.seam_weight;
    pipes.push_back(std::make_unique<pipeline::CapturePipeline>((*studio)->rig(), c));
  }
  // [experiment][variant][view] PSNR sums; [variant] texture ms.
  std::vector<std::vector<std::vector<double>>> psnr(
      2, std::vector<std::vector<double>>(variants.size(), std::vector<double>(views.size(), 0)));
  std::vector<std::vector<double>> texture_ms(variants.size()), split(variants.size());
  std::vector<double> coverage(views.size(), 0), triangles;
  int evaluated = 0;
  sim::ViewRenderer renderer;
  sim::DepthView depth;
  FrameSet set;
  ColorImage rendered, small;
  MaskImage covered, mask;
  // [experiment][variant] seam bias (views variants only; texture::SeamStep).
  std::vector<std::vector<double>> seam(2, std::vector<double>(variants.size(), 0));
  std::vector<pipeline::CaptureResult> results(variants.size());
  for (int i = 0; i < frames; ++i) {
    const std::int64_t index = 15 + 9 * i;  // spread over the wave
    TELEMESH_RETURN_IF_ERROR((*studio)->Render(index, pool, set));
    for (HeldOut& h : views) {
      renderer.RenderDepth((*studio)->scene().geometry, h.camera, h.T_world_cam, pool, depth);
      renderer.RenderColor((*studio)->scene().geometry, h.camera, h.T_world_cam, sim::Lighting{},
                           0.0f, 0, pool, rendered);
      eval::BoxDownsample(rendered.view(), kSuper, h.color);
      mask.Resize(depth.labels.width(), depth.labels.height());
      for (std::size_t p = 0; p < mask.size(); ++p) {
        mask.data()[p] = depth.labels.data()[p] == kBodyIndexNone ? 0 : 255;
      }
      eval::BoxDownsampleMask(mask.view(), kSuper, h.person);
    }
    for (int experiment = 0; experiment < 2; ++experiment) {
      if (experiment == 1) MismatchExposure(set);
      for (std::size_t v = 0; v < variants.size(); ++v) {
        pipeline::CaptureResult& r = results[v];  // reused, as a live loop does
        pipes[v]->Process(set, pool, r);
        if (experiment == 0) {
          texture_ms[v].push_back(r.times.texture_ms);
          split[v].push_back(static_cast<double>(r.texturing.views.vertices_added));
          if (v == 0) triangles.push_back(static_cast<double>(r.mesh.num_triangles()));
        }
        seam[static_cast<std::size_t>(experiment)][v] += texture::SeamStep(r.mesh, r.texture);
        for (std::size_t k = 0; k < views.size(); ++k) {
          const HeldOut& h = views[k];
          texture::RenderMesh(r.mesh, &r.texture, h.camera.intrinsics, h.T_world_cam, rendered,
                              covered);
          eval::BoxDownsample(rendered.view(), kSuper, small);
          eval::BoxDownsampleMask(covered.view(), kSuper, mask);
          covered = mask;
          std::size_t on = 0, person = 0;
          for (std::size_t p = 0; p < mask.size(); ++p) {
            const bool both = covered.data()[p] != 0 && h.person.data()[p] != 0;
            mask.data()[p] = both ? 255 : 0;
            on += both;
            person += h.person.data()[p] != 0;
          }
          auto db = eval::Psnr(small.view(), h.color.view(), mask.view());
          if (!db) return Unexpected(db.error());
          psnr[static_cast<std::size_t>(experiment)][v][k] += *db;
          if (experiment == 0 && v == 0 && person > 0) {
            coverage[k] += static_cast<double>(on) / static_cast<double>(person);
          }
        }
      }
    }
    ++evaluated;
  }
  report.input()[prefix] = {{"profile", config.profile},
                            {"rig", config.rig},
                            {"motion", "wave"},
                            {"frames", evaluated},
                            {"method", "tsdf"},
                            {"voxel_m", 0.01},
                            {"heldout", "960x540, 84x53 deg, 2.1 m, at 45 and 90 deg"},
                            {"exposure_mismatch", "camera 1 colour x (1.25, 1.1, 0.9)"}};
  const double n = evaluated;
  for (std::size_t v = 0; v < variants.size(); ++v) {
    const std::string& variant = variants[v].name;
    report.Add(prefix + "/10mm", "telemesh", "texture_ms", Summarize(texture_ms[v]).median, "ms",
               variant);
    if (variants[v].mode == texture::TextureMode::kViews) {
      report.Add(prefix + "/10mm", "telemesh", "texture_seam_bias", seam[0][v] / n, "", variant);
      report.Add(prefix + "/10mm", "telemesh", "texture_split_vertices", Summarize(split[v]).median,
                 "vertices", variant);
      report.Add(prefix + "-exposure/10mm", "telemesh", "texture_seam_bias", seam[1][v] / n, "",
                 variant);
    }
    for (std::size_t k = 0; k < views.size(); ++k) {
      report.Add(fmt::format("{}/10mm/{}", prefix, views[k].name), "telemesh", "texture_psnr_db",
                 psnr[0][v][k] / n, "dB", variant);
      report.Add(fmt::format("{}-exposure/10mm/{}", prefix, views[k].name), "telemesh",
                 "texture_psnr_db", psnr[1][v][k] / n, "dB", variant);
    }
  }
  for (std::size_t k = 0; k < views.size(); ++k) {
    report.Add(fmt::format("{}/10mm/{}", prefix, views[k].name), "telemesh", "texture_coverage",
               coverage[k] / n, "", "vertex");
  }
  report.Add(prefix + "/10mm", "telemesh", "triangles", Summarize(triangles).median, "", "vertex");
  return {};
}

}  // namespace

Status RunTelepresenceTexture(const SuiteContext& ctx, BenchReport& report) {
  // front-back: seed 001's rig, whose cameras share almost no surface; ring3: three cameras that
  // overlap, where the gain estimate has shared vertices to work on.
  TELEMESH_RETURN_IF_ERROR(RunRig(ctx, "front-back", "studio-texture", report));
  return RunRig(ctx, "ring3", "studio-texture-ring3", report);
}

}  // namespace telemesh::harness
