// telemesh info: describe a dataset, recording or point-cloud file
// Not built yet: issue 4 (real data in, standard formats out) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterInfo(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("info", "describe a dataset, recording or point-cloud file (not built yet: issue 4 (real data in, standard formats out))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("info", "issue 4 (real data in, standard formats out)"); });
}

}  // namespace telemesh::app
