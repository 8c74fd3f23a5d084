// telemesh simulate: render the virtual studio, a scanned room or a robot fleet to files
// Not built yet: issue 3 (virtual studio) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterSimulate(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("simulate", "render the virtual studio, a scanned room or a robot fleet to files (not built yet: issue 3 (virtual studio))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("simulate", "issue 3 (virtual studio)"); });
}

}  // namespace telemesh::app
