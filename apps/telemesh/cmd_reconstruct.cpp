// telemesh reconstruct INPUT --out DIR: the telepresence capture pipeline offline. One mesh per
// frame set (or, with --static, one mesh of a static scene fused at the frames' ground-truth
// poses), a preview picture of the last mesh and a stats JSON with per-stage times and sizes.
#include <charconv>
#include <filesystem>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "capture_options.hpp"
#include "cli.hpp"
#include "frame_range.hpp"
#include "mesh_preview.hpp"
#include "open_source.hpp"
#include "progress.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/obj.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/trajectory.hpp"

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
  std::string poses;  // --poses: a TUM trajectory of the first sensor's depth camera
  bool no_progress = false;
  CaptureOptions capture;
};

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
  // Static fusion takes its poses from --poses, else from the trajectory a scan recorded beside
  // its frames, else from the source's ground truth.
  std::string poses_file = a.poses;
  if (poses_file.empty() && a.is_static && !IsSimSource(a.input) &&
      std::filesystem::is_regular_file(std::filesystem::path(a.input) / "trajectory.txt") &&
      std::filesystem::is_regular_file(std::filesystem::path(a.input) / "rig.json")) {
    poses_file = (std::filesystem::path(a.input) / "trajectory.txt").string();
  }
  std::vector<io::TimedPose> poses;
  if (!poses_file.empty()) {
    if (!a.is_static) {
      return Fail(Error{ErrorCode::kInvalidArgument, "--poses applies to --static only"});
    }
    auto read = io::ReadTumTrajectory(poses_file);
    if (!read) return Fail(read.error());
    poses = std::move(*read);
    spdlog::info("reconstruct: fusing at the {} poses of {}", poses.size(), poses_file);
  }
  const Transform3d T_depth_rig = src.rig().sensors[0].T_rig_depth.Inverse();

  const std::int64_t total = range->Count(src.size());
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
    Transform3d T_world_rig = set.T_world_rig_gt.value_or(Transform3d::Identity());
    if (!poses.empty()) {
      // The frame set's own time, to within a millisecond.
      const auto T = io::InterpolatePose(poses, set.t_ns, 1'000'000);
      if (!T) {
        ++without_pose;
        continue;
      }
      T_world_rig = *T * T_depth_rig;
    }
    if (a.is_static) {
      if (poses.empty() && !set.T_world_rig_gt) ++without_pose;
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
                          {"static", a.is_static},
                          {"poses", poses_file.empty() ? "ground truth" : poses_file}};
  if (a.is_static) {
    if (without_pose > 0 && !poses.empty()) {
      spdlog::warn("reconstruct: {} frame sets have no pose in {}; they were left out",
                   without_pose, poses_file);
    } else if (without_pose > 0) {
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
                "Fuse every frame set at its pose into one mesh of a static scene (poses from "
                "--poses, a scan recording's trajectory.txt, or the source's ground truth)");
  sub->add_option("--poses", a->poses,
                  "With --static: a TUM trajectory of the first camera (e.g. one telemesh scan "
                  "estimated); default: a recording's trajectory.txt, else the source's poses");
  sub->add_flag("--no-progress", a->no_progress, "No progress bar");
  AddCaptureOptions(sub, a->capture);
  AddTextureOptions(sub, a->capture);
  OnRun(sub, [a] { return RunReconstruct(*a); });
}

}  // namespace telemesh::app
