// bench telepresence, textured part: the whole frame as a live capture runs it, from the raw depth
// and colour of the studio's two Kinect v2 (1920x1080 colour) to the textured mesh, for the tsdf
// method at 1 cm and 5 mm and each texture mode (none, vertex, views). 30 frame sets (colour is
// about 12 MB a set); speed only.
#include <fmt/format.h>

#include "telemesh/harness/internal/telepresence.hpp"
#include "telemesh/texture/texture.hpp"

namespace telemesh::harness {

Status RunTelepresenceTextured(const SuiteContext& ctx, BenchReport& report) {
  const int frames = ctx.options.quick ? 8 : 30;
  sim::StudioConfig studio;  // kinect-v2, front-back, wave, noise on, native colour
  studio.color = sim::ColorMode::kNative;
  ctx.Info(fmt::format(
      "bench telepresence: rendering {} studio frame sets with colour for the textured frame",
      frames));
  TELEMESH_ASSIGN_OR_RETURN(const StudioCapture capture, RenderStudio(studio, frames, 0, ctx.pool));
  report.input()["studio_textured"] = {{"profile", studio.profile},
                                       {"rig", studio.rig},
                                       {"motion", "wave"},
                                       {"noise", studio.noise},
                                       {"colour", "native (1920x1080 per camera)"},
                                       {"frames", frames},
                                       {"method", "tsdf"}};
  report.config()["texture_budget_ms"] = {{"studio-textured/10mm", {{"views", 8}}},
                                          {"studio-textured/5mm", {{"views", 25}}}};
  for (const float voxel : {0.01f, 0.005f}) {
    for (const texture::TextureMode mode :
         {texture::TextureMode::kNone, texture::TextureMode::kVertex,
          texture::TextureMode::kViews}) {
      pipeline::CaptureConfig config;
      config.method = pipeline::SurfaceMethod::kTsdf;
      config.voxel_m = voxel;
      config.texture.mode = mode;
      const std::string variant = fmt::format("tsdf+{}", texture::TextureModeName(mode));
      const std::string name = "studio-textured/" + VoxelName(voxel);
      ctx.Info(fmt::format("bench telepresence: {} {}", name, variant));
      RunCase(name, capture, config, ctx.pool, report,
              {.accuracy = false, .texture = true, .variant = variant});
    }
  }
  return {};
}

}  // namespace telemesh::harness
