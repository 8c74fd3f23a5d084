// telemesh bench codec: not built yet (the codec issue (not filed yet)). This file is replaced whole when it is.
#include "bench.hpp"
#include "cli.hpp"

namespace telemesh::app {

int RunBenchCodec(const BenchOptions&, BenchReport&) { return NotBuilt("bench codec", "the codec issue (not filed yet)"); }

}  // namespace telemesh::app
