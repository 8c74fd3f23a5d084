// telemesh bench stream: not built yet (the streaming issue (not filed yet)). This file is replaced whole when it is.
#include "bench.hpp"
#include "cli.hpp"

namespace telemesh::app {

int RunBenchStream(const BenchOptions&, BenchReport&) { return NotBuilt("bench stream", "the streaming issue (not filed yet)"); }

}  // namespace telemesh::app
