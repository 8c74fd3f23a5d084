// telemesh bench fleet: not built yet (the fleet-mapping issue (not filed yet)). This file is replaced whole when it is.
#include "bench.hpp"
#include "cli.hpp"

namespace telemesh::app {

int RunBenchFleet(const BenchOptions&, BenchReport&) { return NotBuilt("bench fleet", "the fleet-mapping issue (not filed yet)"); }

}  // namespace telemesh::app
