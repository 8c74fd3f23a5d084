// The subcommands that are planned but not built yet: each says so and exits with kExitNotBuilt.
// Building one removes its row here and adds its own cmd_<name>.cpp.
#include "cli.hpp"

namespace telemesh::app {
namespace {

struct NotBuiltCommand {
  const char* name;
  const char* description;
  const char* built_by;
};

constexpr NotBuiltCommand kNotBuilt[] = {
    {"scan", "scan a room with a moving camera into a TSDF map", "scene scanning is planned"},
    {"fleet", "fleet mapping: ingest, workers and the map store", "fleet mapping is planned"},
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
