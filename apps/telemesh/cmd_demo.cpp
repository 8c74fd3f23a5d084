// telemesh demo: the main job. A virtual studio (or a real rig) feeds the telepresence capture
// pipeline, whose meshes stream to the web viewer on http://127.0.0.1:8080. Parts that are not
// built yet are named, and the demo runs what exists.
#include <spdlog/spdlog.h>

#include "cli.hpp"

namespace telemesh::app {
namespace {

struct DemoOptions {
  int frames = 0;  // 0 = run until interrupted
  int port = 8080;
  std::string source = "sim://studio?rig=front-back&motion=wave";
};

struct Part {
  const char* name;
  const char* built_by;
  bool built;
};

int RunDemo(const DemoOptions& opt) {
  const Part parts[] = {
      {"virtual studio source", "issue 3", false},
      {"telepresence capture pipeline", "issue 6", false},
      {"mesh codec and relay server", "the streaming issue (not filed yet)", false},
      {"web viewer on http://127.0.0.1", "the viewer issue (not filed yet)", false},
  };
  int missing = 0;
  for (const Part& p : parts) {
    if (!p.built) {
      spdlog::warn("demo: {} is not built yet ({})", p.name, p.built_by);
      ++missing;
    }
  }
  spdlog::info("demo: source {}, {} frames, viewer port {}", opt.source,
               opt.frames > 0 ? std::to_string(opt.frames) : std::string("unlimited"), opt.port);
  if (missing == static_cast<int>(std::size(parts))) {
    spdlog::warn(
        "demo: nothing of the live pipeline is built yet; the foundation (core, io) is ready");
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
                  "Frame source: a sim:// URL, a dataset folder or a device")
      ->default_val(opt->source);
  OnRun(sub, [opt] { return RunDemo(*opt); });
}

}  // namespace telemesh::app
