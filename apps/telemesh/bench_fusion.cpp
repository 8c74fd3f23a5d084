// telemesh bench fusion: not built yet (issue 5 (fusion peers) and the TSDF stage). This file is replaced whole when it is.
#include "bench.hpp"
#include "cli.hpp"

namespace telemesh::app {

int RunBenchFusion(const BenchOptions&, BenchReport&) { return NotBuilt("bench fusion", "issue 5 (fusion peers) and the TSDF stage"); }

}  // namespace telemesh::app
