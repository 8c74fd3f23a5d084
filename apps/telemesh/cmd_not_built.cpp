// The subcommands whose issues have not landed yet: each says so and exits with kExitNotBuilt. An
// issue that builds one removes its row here and adds its own cmd_<name>.cpp.
#include "cli.hpp"

namespace telemesh::app {
namespace {

struct NotBuiltCommand {
  const char* name;
  const char* description;
  const char* built_by;
};

constexpr NotBuiltCommand kNotBuilt[] = {
    {"stream", "capture and send meshes to a relay", "the streaming issue (not filed yet)"},
    {"serve", "run the relay server and the web viewer",
     "the streaming and viewer issues (not filed yet)"},
    {"receive", "receive a stream and write or show it", "the streaming issue (not filed yet)"},
    {"scan", "scan a room with a moving camera into a TSDF map",
     "the scene-scanning issue (not filed yet)"},
    {"fleet", "fleet mapping: ingest, workers and the map store",
     "the fleet-mapping issue (not filed yet)"},
};

}  // namespace

void RegisterNotBuilt(CLI::App& app) {
  for (const NotBuiltCommand& c : kNotBuilt) {
    CLI::App* sub = app.add_subcommand(
        c.name, std::string(c.description) + " (not built yet: " + c.built_by + ")");
    sub->allow_extras();
    OnRun(sub, [c] { return NotBuilt(c.name, c.built_by); });
  }
}

}  // namespace telemesh::app
