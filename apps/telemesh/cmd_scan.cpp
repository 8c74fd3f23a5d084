// telemesh scan: scan a room with a moving camera into a TSDF map
// Not built yet: the scene-scanning issue (not filed yet) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterScan(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("scan", "scan a room with a moving camera into a TSDF map (not built yet: the scene-scanning issue (not filed yet))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("scan", "the scene-scanning issue (not filed yet)"); });
}

}  // namespace telemesh::app
