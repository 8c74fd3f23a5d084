// telemesh eval: accuracy metrics for meshes and trajectories
// Not built yet: issue 5 (benchmarks) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterEval(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("eval", "accuracy metrics for meshes and trajectories (not built yet: issue 5 (benchmarks))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("eval", "issue 5 (benchmarks)"); });
}

}  // namespace telemesh::app
