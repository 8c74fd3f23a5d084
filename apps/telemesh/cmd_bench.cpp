// telemesh bench: run a benchmark suite against the peers
// Not built yet: issue 5 (benchmarks) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterBench(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("bench", "run a benchmark suite against the peers (not built yet: issue 5 (benchmarks))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("bench", "issue 5 (benchmarks)"); });
}

}  // namespace telemesh::app
