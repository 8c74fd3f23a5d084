// telemesh reconstruct INPUT --out DIR: the telepresence capture pipeline offline. One mesh per
// frame set (or, with --static, one mesh of a static scene fused at the frames' ground-truth
// poses), a preview picture of the last mesh and a stats JSON with per-stage times and sizes.
#include <charconv>
#include <filesystem>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "capture_options.hpp"
#include "cli.hpp"
#include "mesh_preview.hpp"
#include "open_source.hpp"
#include "progress.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/obj.hpp"
#include "telemesh/io/ply.hpp"

namespace telemesh::app {
namespace {

using harness::SampleStats;
using harness::Summarize;

struct ReconstructArgs {
  std::string input;
  std::string out;
  std::string format = "ply";
  std::string frames = ":";  // A:B, half open; empty ends mean the stream's ends
  bool is_static = false;
  bool no_progress = false;
  CaptureOptions capture;
};

struct FrameRange {
  std::int64_t first = 0;
  std::int64_t end = -1;  // -1 = to the end
};

Expected<FrameRange> ParseRange(const std::string& text) {
  const auto colon = text.find(':');
  const auto number = [&](const std::string& s, std::int64_t fallback) -> Expected<std::int64_t> {
    if (s.empty()) return fallback;
    std::int64_t v = 0;
    const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || p != s.data() + s.size() || v < 0) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("--frames: '{}' is not a frame range A:B (non-negative "
                                   "integers, either may be empty)",
                                   text));
    }
    return v;
  };
  FrameRange r;
  if (colon == std::string::npos) {  // a single frame
    TELEMESH_ASSIGN_OR_RETURN(r.first, number(text, 0));
    r.end = r.first + 1;
    return r;
  }
  TELEMESH_ASSIGN_OR_RETURN(r.first, number(text.substr(0, colon), 0));
  TELEMESH_ASSIGN_OR_RETURN(r.end, number(text.substr(colon + 1), -1));
  if (r.end >= 0 && r.end <= r.first) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("--frames: '{}' is empty (B must be greater than A)", text));
  }
  return r;
}

// glb and obj carry the texture (views: the cameras' tiled images; atlas: the baked atlas); ply
// keeps the uvs but has no place for the image.
Status WriteMesh(const std::filesystem::path& path, const std::string& format,
                 const TriangleMesh& mesh, const ColorImage& texture) {
  const ColorImage* tex = texture.empty() ? nullptr : &texture;
  if (format == "glb") return io::WriteGlb(path, mesh, tex);
  if (format == "obj") return io::WriteObj(path, mesh, tex);
  return io::WritePly(path, mesh);
}

nlohmann::json TimesJson(const pipeline::StageTimes& t) {
  return {{"undistort_ms", t.undistort_ms}, {"segment_ms", t.segment_ms},
          {"fuse_ms", t.fuse_ms},           {"mesh_ms", t.mesh_ms},
          {"cleanup_ms", t.cleanup_ms},     {"texture_ms", t.texture_ms},
          {"total_ms", t.total_ms()}};
}

int RunReconstruct(const ReconstructArgs& a) {
  auto config = ToCaptureConfig(a.capture);
  if (!config) return Fail(config.error());
  if (a.format != "ply" && a.format != "glb" && a.format != "obj") {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("--format: '{}' is not one of ply, glb, obj", a.format)});
  }
  auto range = ParseRange(a.frames);
  if (!range) return Fail(range.error());
  if (a.is_static && config->method == pipeline::SurfaceMethod::kOrganized) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      "--static needs a volumetric method (tsdf, occupancy or hoppe), not "
                      "organized"});
  }
  const Parallel& pool = Pool();
  auto source = OpenAnySource(a.input, pool);
  if (!source) return Fail(source.error());
  FrameSource& src = **source;
  spdlog::info("reconstruct: {}", src.Describe());
  std::error_code ec;
  std::filesystem::create_directories(a.out, ec);
  if (ec) {
    return Fail(Error{ErrorCode::kIo,
                      fmt::format("{}: cannot create the output folder: {}", a.out, ec.message())});
  }
  const std::filesystem::path out_dir(a.out);
  pipeline::CapturePipeline capture(src.rig(), *config);

  std::int64_t total = -1;
  if (src.size() >= 0) {
    const std::int64_t last = range->end >= 0 ? std::min(range->end, src.size()) : src.size();
    total = std::max<std::int64_t>(0, last - range->first);
  } else if (range->end >= 0) {
    total = range->end - range->first;
  }
  Progress progress("reconstruct", total, !a.no_progress);
  nlohmann::json frames = nlohmann::json::array();
  std::vector<double> total_ms;
  FrameSet set;
  pipeline::CaptureResult last, accumulated;
  std::int64_t done = 0, index = 0, learned = 0, without_pose = 0;
  std::size_t warnings = 0;
  while (range->end < 0 || index < range->end) {
    auto more = src.Next(set);
    if (!more) return Fail(more.error());
    if (!*more) break;
    const std::int64_t i = index++;
    if (learned < a.capture.background_frames) {  // the empty scene first
      if (auto st = capture.LearnBackground(set); !st) return Fail(st.error());
      ++learned;
      continue;
    }
    if (i < range->first) continue;
    const Transform3d T_world_rig = set.T_world_rig_gt.value_or(Transform3d::Identity());
    if (a.is_static) {
      if (!set.T_world_rig_gt) ++without_pose;
      capture.Accumulate(set, pool, T_world_rig, accumulated);
    } else {
      capture.Process(set, pool, last, T_world_rig);
      for (const std::string& w : last.warnings) spdlog::warn("frame {}: {}", i, w);
      warnings += last.warnings.size();
      const auto path = out_dir / fmt::format("mesh_{:06d}.{}", i, a.format);
      if (auto st = WriteMesh(path, a.format, last.mesh, last.texture); !st)
        return Fail(st.error());
      total_ms.push_back(last.times.total_ms());
      frames.push_back({{"frame", i},
                        {"file", path.filename().string()},
                        {"cameras", last.cameras_used},
                        {"vertices", last.mesh.num_vertices()},
                        {"triangles", last.mesh.num_triangles()},
                        {"points", last.points},
                        {"warnings", last.warnings},
                        {"times", TimesJson(last.times)}});
    }
    ++done;
    progress.Update(done);
  }
  progress.Finish();
  if (done == 0) {
    return Fail(Error{ErrorCode::kNotFound,
                      fmt::format("{}: no frames in the range {}", a.input, a.frames)});
  }
  nlohmann::json stats = {{"input", a.input},
                          {"method", a.capture.method},
                          {"texture", a.capture.texture},
                          {"voxel_m", a.capture.voxel_m},
                          {"frames", done},
                          {"static", a.is_static}};
  if (a.is_static) {
    if (without_pose > 0) {
      spdlog::warn(
          "reconstruct: {} of {} frame sets have no ground-truth pose; they were fused "
          "at the identity",
          without_pose, done);
    }
    for (const std::string& w : accumulated.warnings) spdlog::warn("{}", w);
    last = capture.MeshAccumulated(pool);
    last.times.undistort_ms += accumulated.times.undistort_ms;
    last.times.segment_ms += accumulated.times.segment_ms;
    last.times.fuse_ms += accumulated.times.fuse_ms;
    const auto path = out_dir / fmt::format("mesh.{}", a.format);
    if (auto st = WriteMesh(path, a.format, last.mesh, last.texture); !st) return Fail(st.error());
    stats["mesh"] = {{"file", path.filename().string()},
                     {"vertices", last.mesh.num_vertices()},
                     {"triangles", last.mesh.num_triangles()},
                     {"times", TimesJson(last.times)}};
    spdlog::info("reconstruct: fused {} frame sets into {} ({} triangles)", done, path.string(),
                 last.mesh.num_triangles());
  } else {
    const SampleStats s = Summarize(total_ms);
    stats["per_frame"] = frames;
    stats["median_ms"] = s.median;
    stats["p90_ms"] = s.p90;
    stats["warnings"] = warnings;
    spdlog::info(
        "reconstruct: {} meshes in {}; median {:.2f} ms per frame (p90 {:.2f}), last "
        "mesh {} triangles{}",
        done, a.out, s.median, s.p90, last.mesh.num_triangles(),
        warnings ? fmt::format(", {} warnings", warnings) : "");
  }
  if (!last.mesh.empty()) {
    const ColorImage picture = RenderMeshPreview(
        last.mesh, IsSimSource(a.input) ? Eigen::Vector3f(0, 0, 1) : Eigen::Vector3f(0, -1, 0));
    if (auto st = io::WriteColorImage(out_dir / "preview.png", picture.view()); !st) {
      return Fail(st.error());
    }
  }
  return WriteJson(stats, (out_dir / "stats.json").string());
}

}  // namespace

void RegisterReconstruct(CLI::App& app) {
  auto a = std::make_shared<ReconstructArgs>();
  CLI::App* sub = app.add_subcommand(
      "reconstruct", "Reconstruct a mesh per frame set (or one static mesh) from RGB-D input");
  sub->add_option("input", a->input, "A dataset folder, rig folder, recording or sim:// URL")
      ->required();
  sub->add_option("--out", a->out, "Output folder (meshes, preview.png, stats.json)")->required();
  sub->add_option("--format", a->format, "Mesh format: ply, glb or obj")->default_val(a->format);
  sub->add_option("--frames", a->frames, "Frame sets A:B (half open; A: or :B or N for one frame)")
      ->default_val(a->frames);
  sub->add_flag("--static", a->is_static,
                "Fuse every frame set at its ground-truth pose into one mesh of a static scene");
  sub->add_flag("--no-progress", a->no_progress, "No progress bar");
  AddCaptureOptions(sub, a->capture);
  AddTextureOptions(sub, a->capture);
  OnRun(sub, [a] { return RunReconstruct(*a); });
}

}  // namespace telemesh::app
