// What every subcommand shares: global options, logging, the thread pool, JSON output and exit
// codes.
#pragma once

#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "telemesh/core/error.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::app {

// Exit codes of the telemesh program.
inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 1;     // the command failed (bad input, I/O, ...)
inline constexpr int kExitUsage = 2;     // bad command line (CLI11's own code for parse errors)
inline constexpr int kExitNotBuilt = 3;  // the command or feature is not in this version yet

struct GlobalOptions {
  int threads = 0;    // 0 = every core
  int verbosity = 0;  // -v: +1 each, -q: -1
};

// Set up by main() before any subcommand runs.
const GlobalOptions& Globals();
// The pool every subcommand runs its parallel work on, sized by --threads.
const Parallel& Pool();

// Logs an Error at error level and returns kExitError.
int Fail(const Error& error);
// For commands this version does not include yet: logs "telemesh COMMAND WILL; this version does
// not include it yet" (`will`: what it will do, e.g. "will scan a room ...") and returns
// kExitNotBuilt.
int NotBuilt(const std::string& command, const std::string& what);
// Writes `doc` (pretty-printed) to `path`, or to stdout when path is "-".
int WriteJson(const nlohmann::json& doc, const std::string& path);

// Attaches `run` as the subcommand's action: a non-zero return becomes the process's exit code.
template <typename Run>
void OnRun(CLI::App* sub, Run run) {
  sub->callback([run = std::move(run)]() {
    const int rc = run();
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

// Each subcommand lives in its own cmd_<name>.cpp and registers itself here.
void RegisterDemo(CLI::App& app);
void RegisterSimulate(CLI::App& app);
void RegisterInfo(CLI::App& app);
void RegisterBench(CLI::App& app);
void RegisterEval(CLI::App& app);
void RegisterReconstruct(CLI::App& app);
void RegisterScan(CLI::App& app);
void RegisterFleet(CLI::App& app);
void RegisterCalibrate(CLI::App& app);
void RegisterRecord(CLI::App& app);
void RegisterReplay(CLI::App& app);
void RegisterStream(CLI::App& app);
void RegisterReceive(CLI::App& app);
void RegisterServe(CLI::App& app);
void RegisterWriteVectors(CLI::App& app);
// The subcommands this version does not include yet (cmd_not_built.cpp).
void RegisterNotBuilt(CLI::App& app);

}  // namespace telemesh::app
