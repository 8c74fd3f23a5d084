// telemesh calibrate: refine a rig's extrinsics from a capture
// Not built yet: issue 6 (telepresence capture) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterCalibrate(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("calibrate", "refine a rig's extrinsics from a capture (not built yet: issue 6 (telepresence capture))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("calibrate", "issue 6 (telepresence capture)"); });
}

}  // namespace telemesh::app
