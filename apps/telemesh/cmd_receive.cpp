// telemesh receive: receive a stream and write or show it
// Not built yet: the streaming issue (not filed yet) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterReceive(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("receive", "receive a stream and write or show it (not built yet: the streaming issue (not filed yet))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("receive", "the streaming issue (not filed yet)"); });
}

}  // namespace telemesh::app
