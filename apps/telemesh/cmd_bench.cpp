// telemesh bench SUITE [--quick] [--json FILE] [--peers]: runs a suite of the harness stage
// (src/telemesh/harness/) with spdlog for its messages and a progress bar, and prints or writes
// its report.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include <spdlog/spdlog.h>

#include "build_info.hpp"
#include "cli.hpp"
#include "progress.hpp"
#include "telemesh/harness/report.hpp"
#include "telemesh/harness/suite.hpp"

namespace telemesh::app {
namespace {

using BenchOptions = harness::SuiteOptions;
using harness::BenchReport;

// The source tree this binary was built from (for the peer runners in bench/peers/).
std::string SourceDir() { return TELEMESH_SOURCE_DIR; }

using SuiteFn = int (*)(const BenchOptions&, BenchReport&);
struct Suite {
  const char* name;
  SuiteFn run;       // nullptr: not in this version yet
  const char* will;  // what it will measure, while run is nullptr
};

// The PCL peer lands beside this binary (bench/CMakeLists.txt) where PCL was found at build time.
std::string PclPeerPath() {
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : (self.parent_path() / "telemesh_pcl_mesh").string();
}

// A harness suite with the program's logging and progress.
template <Status (*Run)(const harness::SuiteContext&, BenchReport&)>
int RunHarness(const BenchOptions& options, BenchReport& report) {
  auto bar = std::make_shared<std::unique_ptr<Progress>>();
  harness::SuiteContext ctx{
      .options = options,
      .pool = Pool(),
      .log =
          [](harness::LogLevel level, const std::string& message) {
            if (level == harness::LogLevel::kWarn) {
              spdlog::warn("{}", message);
            } else {
              spdlog::info("{}", message);
            }
          },
      .progress =
          [bar](const std::string& label, std::int64_t done, std::int64_t total) {
            if (!*bar) *bar = std::make_unique<Progress>(label, total);
            (*bar)->Update(done);
            if (done >= total) {
              (*bar)->Finish();
              bar->reset();
            }
          }};
  ctx.options.source_dir = SourceDir();
  ctx.options.pcl_peer = PclPeerPath();
  if (Status st = Run(ctx, report); !st) return Fail(st.error());
  return kExitOk;
}

constexpr Suite kSuites[] = {
    {"sim", RunHarness<harness::RunSimSuite>, ""},
    {"fusion", RunHarness<harness::RunFusionSuite>, ""},
    {"telepresence", RunHarness<harness::RunTelepresenceSuite>, ""},
    {"codec", RunHarness<harness::RunCodecSuite>, ""},
    {"stream", RunHarness<harness::RunStreamSuite>, ""},
    {"scan", RunHarness<harness::RunScanSuite>, ""},
    {"fleet", RunHarness<harness::RunFleetSuite>, ""},
};

struct Args {
  std::string suite;
  std::string json_path;
  BenchOptions options;
};

std::string DefaultDataDir() {
  if (const char* env = std::getenv("TELEMESH_DATA"); env && *env) return env;
  return "../shared/data";
}

int Run(const Args& args) {
  for (const Suite& s : kSuites) {
    if (args.suite != s.name) continue;
    if (!s.run) return NotBuilt("bench " + args.suite, s.will);
    BenchReport report(s.name);
    report.config()["quick"] = args.options.quick;
    report.config()["peers"] = args.options.peers;
    const int rc = s.run(args.options, report);
    if (rc != kExitOk) return rc;
    std::fputs(report.Table().c_str(), stdout);
    if (!args.json_path.empty()) {
      const int threads = Pool().threads();
      return WriteJson(
          report.ToJson(harness::MachineInfo(
              threads, {.version = kVersion, .git = kGitHash, .build_type = kBuildType})),
          args.json_path);
    }
    return kExitOk;
  }
  spdlog::error("bench: unknown suite '{}'", args.suite);
  return kExitUsage;
}

}  // namespace

void RegisterBench(CLI::App& app) {
  auto args = std::make_shared<Args>();
  args->options.data_dir = DefaultDataDir();
  CLI::App* sub = app.add_subcommand(
      "bench", "Run a benchmark suite: telemesh and its peers on the same input");
  std::vector<std::string> names;
  for (const Suite& s : kSuites) names.emplace_back(s.name);
  sub->add_option("suite", args->suite, "Suite to run")->required()->check(CLI::IsMember(names));
  sub->add_flag("--quick", args->options.quick, "Short run that fits in a minute (CI)");
  sub->add_flag("--peers", args->options.peers,
                "Also run the peers (Open3D, PCL; scripts/setup --peers)");
  sub->add_option("--repetitions", args->options.repetitions,
                  "Repetitions per case (0 = the suite's default)")
      ->default_val(0);
  sub->add_option("--json", args->json_path,
                  "Write the results as JSON to this file ('-' = stdout; default: not written)");
  sub->add_option("--data", args->options.data_dir, "Shared data folder")
      ->default_val(args->options.data_dir);
  OnRun(sub, [args] { return Run(*args); });
}

}  // namespace telemesh::app
