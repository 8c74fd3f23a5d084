// telemesh fleet: fleet mapping: ingest, workers and the map store
// Not built yet: the fleet-mapping issue (not filed yet) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterFleet(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("fleet", "fleet mapping: ingest, workers and the map store (not built yet: the fleet-mapping issue (not filed yet))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("fleet", "the fleet-mapping issue (not filed yet)"); });
}

}  // namespace telemesh::app
