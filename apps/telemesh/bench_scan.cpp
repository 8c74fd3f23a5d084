// telemesh bench scan: not built yet (the scene-scanning issue (not filed yet)). This file is replaced whole when it is.
#include "bench.hpp"
#include "cli.hpp"

namespace telemesh::app {

int RunBenchScan(const BenchOptions&, BenchReport&) { return NotBuilt("bench scan", "the scene-scanning issue (not filed yet)"); }

}  // namespace telemesh::app
