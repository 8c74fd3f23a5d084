// telemesh bench sim: not built yet (issue 3 (virtual studio)). This file is replaced whole when it is.
#include "bench.hpp"
#include "cli.hpp"

namespace telemesh::app {

int RunBenchSim(const BenchOptions&, BenchReport&) { return NotBuilt("bench sim", "issue 3 (virtual studio)"); }

}  // namespace telemesh::app
