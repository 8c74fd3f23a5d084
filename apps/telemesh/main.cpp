// telemesh: the one command-line program. Each subcommand is in cmd_<name>.cpp.
#include <cstdio>
#include <optional>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "build_info.hpp"
#include "cli.hpp"

namespace telemesh::app {
namespace {

GlobalOptions g_options;
std::optional<Parallel> g_pool;

void SetUpLogging(int verbosity) {
  auto logger = spdlog::stderr_color_mt("telemesh");
  logger->set_pattern("%^[%L]%$ %v");
  spdlog::set_default_logger(logger);
  spdlog::level::level_enum level = spdlog::level::info;
  if (verbosity >= 2)
    level = spdlog::level::trace;
  else if (verbosity == 1)
    level = spdlog::level::debug;
  else if (verbosity == -1)
    level = spdlog::level::warn;
  else if (verbosity <= -2)
    level = spdlog::level::err;
  spdlog::set_level(level);
}

std::string VersionText() {
  return fmt::format("telemesh {} (git {}, {} build)\nfeatures: {}", kVersion, kGitHash, kBuildType,
                     kFeatures);
}

}  // namespace

const GlobalOptions& Globals() { return g_options; }
const Parallel& Pool() {
  if (!g_pool) g_pool.emplace(g_options.threads);
  return *g_pool;
}

int Fail(const Error& error) {
  spdlog::error("{}", error.message);
  return kExitError;
}

int NotBuilt(const std::string& command, const std::string& what) {
  spdlog::error("telemesh {} {}; this version does not include it yet", command, what);
  return kExitNotBuilt;
}

int WriteJson(const nlohmann::json& doc, const std::string& path) {
  const std::string text = doc.dump(2) + "\n";
  if (path == "-" || path.empty()) {
    std::fwrite(text.data(), 1, text.size(), stdout);
    return kExitOk;
  }
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f || std::fwrite(text.data(), 1, text.size(), f) != text.size()) {
    if (f) std::fclose(f);
    spdlog::error("{}: cannot write JSON", path);
    return kExitError;
  }
  std::fclose(f);
  return kExitOk;
}

}  // namespace telemesh::app

int main(int argc, char** argv) {
  using namespace telemesh::app;
  CLI::App app{"telemesh: live 3D capture, reconstruction and streaming from depth sensors",
               "telemesh"};
  app.set_version_flag("--version", VersionText(),
                       "Print the version, git hash and optional features, then exit");
  app.require_subcommand(1);
  app.fallthrough();
  int verbose = 0, quiet = 0;
  app.add_flag("-v,--verbose", verbose, "More log output on stderr (-vv: trace)");
  app.add_flag("-q,--quiet", quiet, "Less log output on stderr (-qq: errors only)");
  app.add_option("--threads", g_options.threads, "Worker threads (0 = every core)")
      ->default_val(0)
      ->check(CLI::Range(0, 1024));
  app.parse_complete_callback([&] {
    g_options.verbosity = verbose - quiet;
    SetUpLogging(g_options.verbosity);
  });

  RegisterDemo(app);
  RegisterSimulate(app);
  RegisterInfo(app);
  RegisterBench(app);
  RegisterEval(app);
  RegisterReconstruct(app);
  RegisterScan(app);
  RegisterFleet(app);
  RegisterCalibrate(app);
  RegisterRecord(app);
  RegisterReplay(app);
  RegisterStream(app);
  RegisterReceive(app);
  RegisterServe(app);
  RegisterWriteVectors(app);
  RegisterNotBuilt(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every bad command line exits kExitUsage, whatever CLI11's own
    // code.
    return app.exit(e) == 0 ? kExitOk : kExitUsage;
  }
  return kExitOk;
}
