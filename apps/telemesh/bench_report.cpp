#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <thread>

#include <fmt/format.h>
#include <sys/utsname.h>

#include "bench.hpp"
#include "build_info.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::app {

SampleStats Summarize(std::vector<double> samples) {
  SampleStats s;
  s.n = samples.size();
  if (samples.empty()) return s;
  std::sort(samples.begin(), samples.end());
  auto quantile = [&](double q) {
    const double pos = q * static_cast<double>(samples.size() - 1);
    const auto lo = static_cast<std::size_t>(pos);
    const std::size_t hi = std::min(lo + 1, samples.size() - 1);
    return samples[lo] + (pos - static_cast<double>(lo)) * (samples[hi] - samples[lo]);
  };
  s.median = quantile(0.5);
  s.p90 = quantile(0.9);
  s.min = samples.front();
  s.max = samples.back();
  double sum = 0;
  for (double v : samples) sum += v;
  s.mean = sum / static_cast<double>(samples.size());
  return s;
}

void BenchReport::AddFrameTimes(const std::string& case_name, const std::string& system,
                                const std::vector<double>& ms, const std::string& variant) {
  const SampleStats s = Summarize(ms);
  Add(case_name, system, "ms_per_frame", s.median, "ms", variant);
  Add(case_name, system, "ms_per_frame_p90", s.p90, "ms", variant);
  Add(case_name, system, "fps", s.median > 0 ? 1000.0 / s.median : 0.0, "1/s", variant);
}

void BenchReport::AddSpeedRatios(const std::string& system, const std::string& other,
                                 const std::string& metric, const std::string& ratio_suffix) {
  std::map<std::string, double> mine, theirs;
  for (const BenchRecord& r : results_) {
    if (r.metric != metric || r.published || !(r.value > 0)) continue;
    if (r.system == system && r.variant.empty()) mine[r.case_name] = r.value;
    if (r.system == other) {
      auto [it, inserted] = theirs.emplace(r.case_name, r.value);
      if (!inserted) it->second = std::min(it->second, r.value);  // the peer at its best
    }
  }
  for (const auto& [c, t] : mine) {
    auto it = theirs.find(c);
    if (it != theirs.end()) Add(c, system, "ratio_vs_" + other + ratio_suffix, it->second / t, "x");
  }
}

nlohmann::json BenchReport::ToJson(int threads) const {
  nlohmann::json results = nlohmann::json::array();
  for (const BenchRecord& r : results_) {
    nlohmann::json j = {{"case", r.case_name},
                        {"system", r.system},
                        {"metric", r.metric},
                        {"value", r.value},
                        {"unit", r.unit}};
    if (r.published) j["published"] = true;
    if (!r.variant.empty()) j["variant"] = r.variant;
    results.push_back(std::move(j));
  }
  return {{"suite", suite_},
          {"machine", MachineInfo(threads)},
          {"input", input_},
          {"config", config_},
          {"results", results}};
}

void BenchReport::Print() const {
  std::printf("%-16s %-10s %-34s %-22s %12s %s\n", "case", "system", "variant", "metric", "value",
              "unit");
  for (const BenchRecord& r : results_) {
    std::printf("%-16s %-10s %-34s %-22s %12.4g %s%s\n", r.case_name.c_str(), r.system.c_str(),
                r.variant.c_str(), r.metric.c_str(), r.value, r.unit.c_str(),
                r.published ? " (published)" : "");
  }
}

nlohmann::json MachineInfo(int threads) {
  std::string cpu = "unknown";
  std::ifstream info("/proc/cpuinfo");
  for (std::string line; std::getline(info, line);) {
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos) cpu = line.substr(colon + 2);
      break;
    }
  }
  struct utsname u {};
  uname(&u);
  return {{"cpu", cpu},          {"cores", HardwareThreads()},
          {"threads", threads},  {"os", fmt::format("{} {}", u.sysname, u.release)},
          {"build", kBuildType}, {"version", kVersion},
          {"git", kGitHash}};
}

double PeakRssMb() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;  // kB
  }
  return 0;
}

std::string SourceDir() { return TELEMESH_SOURCE_DIR; }

std::optional<std::string> RunCapture(const std::string& command) {
  FILE* p = popen(command.c_str(), "r");
  if (p == nullptr) return std::nullopt;
  std::string out;
  char buf[1 << 14];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  if (pclose(p) != 0) return std::nullopt;
  return out;
}

}  // namespace telemesh::app
