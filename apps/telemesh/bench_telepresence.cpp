// telemesh bench telepresence: not built yet (issue 6 (telepresence capture)). This file is replaced whole when it is.
#include "bench.hpp"
#include "cli.hpp"

namespace telemesh::app {

int RunBenchTelepresence(const BenchOptions&, BenchReport&) { return NotBuilt("bench telepresence", "issue 6 (telepresence capture)"); }

}  // namespace telemesh::app
