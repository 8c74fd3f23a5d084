// telemesh stream: capture and send meshes to a relay
// Not built yet: the streaming issue (not filed yet) builds it. This file is replaced whole when it is.
#include "cli.hpp"

namespace telemesh::app {

void RegisterStream(CLI::App& app) {
  CLI::App* sub = app.add_subcommand("stream", "capture and send meshes to a relay (not built yet: the streaming issue (not filed yet))");
  sub->allow_extras();
  OnRun(sub, [] { return NotBuilt("stream", "the streaming issue (not filed yet)"); });
}

}  // namespace telemesh::app
