// The benchmark report: every `telemesh bench SUITE` fills one and writes it as JSON. The JSON is
// a contract (docs/benchmarks.md): {"suite", "machine", "input", "config", "results": [{"case",
// "system", "metric", "value", "unit"[, "published"][, "variant"]}]}; extend it, never rename.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace telemesh::harness {

struct BenchRecord {
  std::string case_name;  // JSON "case"
  std::string system;     // telemesh, open3d, pcl, seed-NNN
  std::string metric;     // ms_per_frame, fps, fscore_1cm, ... (docs/benchmarks.md lists them)
  double value = 0;
  std::string unit;
  bool published = false;  // a figure from a paper, not measured here
  std::string variant;     // optional: which configuration of the system ("VoxelBlockGrid")
};

struct SampleStats {
  double median = 0, p90 = 0, mean = 0, min = 0, max = 0;
  std::size_t n = 0;
};
// Quantiles by linear interpolation between the sorted samples (median of {1, 2, 3, 10} is 2.5);
// all zero for no samples.
SampleStats Summarize(std::vector<double> samples);

// One ratio AddSpeedRatios wrote: `ratio` = theirs / ours on `metric` (a time: higher = we are
// faster), taken against the other system's fastest variant on the case.
struct SpeedRatio {
  std::string case_name, variant;  // our row
  std::string against_variant;     // the other system's fastest variant ("" = none named)
  double ours = 0, theirs = 0, ratio = 0;
};

// What the binary was built as, for MachineInfo (apps know it; libraries do not).
struct BuildStamp {
  std::string version, git, build_type;
};

class BenchReport {
 public:
  explicit BenchReport(std::string suite) : suite_(std::move(suite)) {}
  const std::string& suite() const { return suite_; }

  void Add(BenchRecord r) { results_.push_back(std::move(r)); }
  void Add(const std::string& case_name, const std::string& system, const std::string& metric,
           double value, const std::string& unit, const std::string& variant = "") {
    results_.push_back({case_name, system, metric, value, unit, false, variant});
  }
  // Per-frame times in ms: adds ms_per_frame (median), ms_per_frame_p90 and fps (from the median).
  void AddFrameTimes(const std::string& case_name, const std::string& system,
                     const std::vector<double>& ms, const std::string& variant = "");
  // ratio_vs_<other><suffix> (docs/benchmarks.md): how many times faster `system` is than `other`
  // on every case where both measured `metric`, against `other`'s fastest variant there (its rows
  // without the metric, published or not positive are not candidates). Written for `system`'s
  // rows without a variant when `variants` is empty, else for its rows of those variants (the
  // ratio carries the row's variant). Returns what it wrote, for the report's notes.
  std::vector<SpeedRatio> AddSpeedRatios(const std::string& system, const std::string& other,
                                         const std::string& metric = "ms_per_frame",
                                         const std::string& suffix = "",
                                         const std::vector<std::string>& variants = {});

  nlohmann::json& input() { return input_; }
  nlohmann::json& config() { return config_; }
  const std::vector<BenchRecord>& results() const { return results_; }
  // The first record of that case, system, metric and variant; nullptr when there is none.
  const BenchRecord* Find(const std::string& case_name, const std::string& system,
                          const std::string& metric, const std::string& variant = "") const;

  // The contract's document; `machine` is MachineInfo's object.
  nlohmann::json ToJson(const nlohmann::json& machine) const;
  // A fixed-width table, one record a line, for a terminal.
  std::string Table() const;

 private:
  std::string suite_;
  nlohmann::json input_ = nlohmann::json::object();
  nlohmann::json config_ = nlohmann::json::object();
  std::vector<BenchRecord> results_;
};

// CPU model, cores, threads used, OS, build type, version and git hash.
nlohmann::json MachineInfo(int threads, const BuildStamp& build);
// Peak resident memory of this process so far, in MiB (VmHWM; 0 where /proc has none).
double PeakRssMb();
// Runs a shell command and returns what it printed on stdout; nullopt if it could not start or
// exited non-zero.
std::optional<std::string> RunCapture(const std::string& command);

}  // namespace telemesh::harness
