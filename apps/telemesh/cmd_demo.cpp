// telemesh demo: the main job. The virtual studio (or any source) feeds the telepresence capture
// pipeline frame by frame; the meshes will stream to the web viewer on http://127.0.0.1:8080 once
// the codec, relay and viewer land. Until then the demo runs the pipeline that exists, reports its
// per-stage times, and names what is missing.
#include <chrono>
#include <csignal>

#include <spdlog/spdlog.h>

#include "capture_options.hpp"
#include "cli.hpp"
#include "mesh_preview.hpp"
#include "open_source.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/pipeline/capture.hpp"

namespace telemesh::app {
namespace {

using Clock = std::chrono::steady_clock;
using harness::Summarize;

struct DemoOptions {
  int frames = 0;  // 0 = run until interrupted
  int port = 8080;
  std::string source = "sim://studio?rig=front-back&motion=wave&profile=kinect-v2";
  CaptureOptions capture;
  std::string mesh_out;
  std::string preview;
  bool realtime = true;
};

volatile std::sig_atomic_t g_stop = 0;
void OnSignal(int) { g_stop = 1; }

int RunDemo(const DemoOptions& opt) {
  spdlog::warn(
      "demo: the mesh codec, the relay server and the web viewer on http://127.0.0.1:{} are not "
      "built yet; running capture and reconstruction only",
      opt.port);
  const Parallel& pool = Pool();
  auto source = OpenAnySource(opt.source, pool);
  if (!source) return Fail(source.error());
  spdlog::info("demo: {}", (*source)->Describe());
  auto cfg = ToCaptureConfig(opt.capture);
  if (!cfg) return Fail(cfg.error());
  pipeline::CapturePipeline capture((*source)->rig(), *cfg);

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::vector<double> read_ms, undistort_ms, fuse_ms, mesh_ms, total_ms;
  FrameSet set;
  pipeline::CaptureResult last;
  const auto start = Clock::now();
  auto last_log = start;
  int done = 0;
  while (!g_stop && (opt.frames == 0 || done < opt.frames)) {
    const auto t0 = Clock::now();
    auto more = (*source)->Next(set);
    if (!more) return Fail(more.error());
    if (!*more) break;
    const auto t1 = Clock::now();
    capture.Process(set, pool, last, set.T_world_rig_gt.value_or(Transform3d::Identity()));
    const double read = std::chrono::duration<double, std::milli>(t1 - t0).count();
    read_ms.push_back(read);
    undistort_ms.push_back(last.times.undistort_ms);
    fuse_ms.push_back(last.times.fuse_ms);
    mesh_ms.push_back(last.times.mesh_ms);
    total_ms.push_back(read + last.times.total_ms());
    ++done;
    if (opt.realtime && (*source)->size() < 0) {
      // A live source paces itself at 30 fps: never run ahead of the cameras.
      const auto due = start + std::chrono::microseconds(static_cast<std::int64_t>(done) * 33333);
      std::this_thread::sleep_until(due);
    }
    if (Clock::now() - last_log > std::chrono::seconds(2)) {
      last_log = Clock::now();
      spdlog::info(
          "demo: frame {}: {} cameras, {} triangles; source {:.1f} ms, undistort {:.1f}, fuse "
          "{:.1f}, "
          "mesh {:.1f}",
          done, last.cameras_used, last.mesh.num_triangles(), read, last.times.undistort_ms,
          last.times.fuse_ms, last.times.mesh_ms);
    }
  }
  if (done == 0) return Fail(Error{ErrorCode::kNotFound, opt.source + ": no frames"});
  const double wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  spdlog::info(
      "demo: {} frames in {:.1f} s; median per frame: source {:.2f} ms, undistort {:.2f} ms, fuse "
      "{:.2f} "
      "ms, mesh {:.2f} ms, total {:.2f} ms ({:.0f} fps possible); last mesh {} vertices, {} "
      "triangles",
      done, wall_s, Summarize(read_ms).median, Summarize(undistort_ms).median,
      Summarize(fuse_ms).median, Summarize(mesh_ms).median, Summarize(total_ms).median,
      1000.0 / Summarize(total_ms).median, last.mesh.num_vertices(), last.mesh.num_triangles());
  if (!opt.mesh_out.empty()) {
    if (auto st = io::WritePly(opt.mesh_out, last.mesh); !st) return Fail(st.error());
    spdlog::info("demo: wrote the last mesh to {}", opt.mesh_out);
  }
  if (!opt.preview.empty()) {
    // The simulator's world is z-up; datasets come in camera-style frames (y down).
    const bool sim = IsSimSource(opt.source);
    const ColorImage picture =
        RenderMeshPreview(last.mesh, sim ? Eigen::Vector3f(0, 0, 1) : Eigen::Vector3f(0, -1, 0));
    if (auto st = io::WriteColorImage(opt.preview, picture.view()); !st) return Fail(st.error());
    spdlog::info("demo: wrote a picture of the last mesh to {}", opt.preview);
  }
  return kExitOk;
}

}  // namespace

void RegisterDemo(CLI::App& app) {
  auto opt = std::make_shared<DemoOptions>();
  CLI::App* sub =
      app.add_subcommand("demo", "Run the live telepresence demo on the built-in virtual studio");
  sub->add_option("--frames", opt->frames,
                  "Stop after this many frames (0 = run until interrupted)")
      ->default_val(0)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--port", opt->port, "HTTP/WebSocket port of the viewer on 127.0.0.1")
      ->default_val(8080)
      ->check(CLI::Range(1, 65535));
  sub->add_option("--source", opt->source,
                  "Frame source: a sim:// URL (docs/simulator.md) or a dataset folder")
      ->default_val(opt->source);
  AddCaptureOptions(sub, opt->capture);
  sub->add_option("--mesh-out", opt->mesh_out,
                  "Write the last frame's mesh to this PLY file (default: none)");
  sub->add_option(
      "--preview", opt->preview,
      "Write shaded views of the last frame's mesh to this PNG or JPEG (default: none)");
  sub->add_flag("!--no-realtime", opt->realtime,
                "Run a live source as fast as possible instead of at 30 fps");
  OnRun(sub, [opt] { return RunDemo(*opt); });
}

}  // namespace telemesh::app
