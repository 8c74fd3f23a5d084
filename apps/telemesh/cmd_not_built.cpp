// The subcommands this version does not include yet: each says what it will do and exits with
// kExitNotBuilt. Adding one removes its row here and adds its own cmd_<name>.cpp.
#include <array>

#include "cli.hpp"

namespace telemesh::app {
namespace {

struct NotBuiltCommand {
  const char* name;
  const char* description;  // what it will do, for --help
  const char* will;         // the same as a sentence's predicate, for the error
};

// Every command of this version is built (`fleet map` says it is not, in cmd_fleet.cpp).
constexpr std::array<NotBuiltCommand, 0> kNotBuilt{};

}  // namespace

void RegisterNotBuilt(CLI::App& app) {
  for (const NotBuiltCommand& c : kNotBuilt) {
    CLI::App* sub = app.add_subcommand(c.name, c.description);
    sub->allow_extras();
    OnRun(sub, [c] { return NotBuilt(c.name, c.will); });
  }
}

}  // namespace telemesh::app
