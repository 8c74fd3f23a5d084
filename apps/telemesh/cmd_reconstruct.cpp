// telemesh reconstruct: reconstruct a textured mesh per frame from RGB-D input
// Not built yet: issue 6 (telepresence capture) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterReconstruct(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("reconstruct", "reconstruct a textured mesh per frame from RGB-D input (not built yet: issue 6 (telepresence capture))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("reconstruct", "issue 6 (telepresence capture)"); });
}

}  // namespace telemesh::app
