// telemesh serve: run the relay server and the web viewer
// Not built yet: the streaming and viewer issues (not filed yet) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterServe(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("serve", "run the relay server and the web viewer (not built yet: the streaming and viewer issues (not filed yet))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("serve", "the streaming and viewer issues (not filed yet)"); });
}

}  // namespace telemesh::app
