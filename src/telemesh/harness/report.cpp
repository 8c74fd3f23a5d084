#include "telemesh/harness/report.hpp"

#include <sys/utsname.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>

#include <fmt/format.h>

#include "telemesh/core/parallel.hpp"

namespace telemesh::harness {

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

std::vector<SpeedRatio> BenchReport::AddSpeedRatios(const std::string& system,
                                                    const std::string& other,
                                                    const std::string& metric,
                                                    const std::string& suffix,
                                                    const std::vector<std::string>& variants) {
  struct Best {
    double value;
    std::string variant;
  };
  std::vector<const BenchRecord*> mine;
  std::map<std::string, Best> theirs;  // by case: the other system at its best
  for (const BenchRecord& r : results_) {
    if (r.metric != metric || r.published || !(r.value > 0)) continue;
    if (r.system == system) {
      const bool wanted = variants.empty() ? r.variant.empty()
                                           : std::find(variants.begin(), variants.end(),
                                                       r.variant) != variants.end();
      if (wanted) mine.push_back(&r);
    }
    if (r.system == other) {
      auto [it, inserted] = theirs.emplace(r.case_name, Best{r.value, r.variant});
      if (!inserted && r.value < it->second.value) it->second = {r.value, r.variant};
    }
  }
  std::vector<SpeedRatio> written;
  for (const BenchRecord* r : mine) {
    auto it = theirs.find(r->case_name);
    if (it == theirs.end()) continue;
    written.push_back({r->case_name, r->variant, it->second.variant, r->value, it->second.value,
                       it->second.value / r->value});
  }
  for (const SpeedRatio& s : written) {
    Add(s.case_name, system, "ratio_vs_" + other + suffix, s.ratio, "x", s.variant);
  }
  return written;
}

const BenchRecord* BenchReport::Find(const std::string& case_name, const std::string& system,
                                     const std::string& metric, const std::string& variant) const {
  for (const BenchRecord& r : results_) {
    if (r.case_name == case_name && r.system == system && r.metric == metric &&
        r.variant == variant) {
      return &r;
    }
  }
  return nullptr;
}

nlohmann::json BenchReport::ToJson(const nlohmann::json& machine) const {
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
          {"machine", machine},
          {"input", input_},
          {"config", config_},
          {"results", results}};
}

std::string BenchReport::Table() const {
  std::string out = fmt::format("{:<16} {:<10} {:<34} {:<22} {:>12} {}\n", "case", "system",
                                "variant", "metric", "value", "unit");
  for (const BenchRecord& r : results_) {
    out += fmt::format("{:<16} {:<10} {:<34} {:<22} {:>12.4g} {}{}\n", r.case_name, r.system,
                       r.variant, r.metric, r.value, r.unit, r.published ? " (published)" : "");
  }
  return out;
}

nlohmann::json MachineInfo(int threads, const BuildStamp& build) {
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
  return {{"cpu", cpu},
          {"cores", HardwareThreads()},
          {"threads", threads},
          {"os", fmt::format("{} {}", u.sysname, u.release)},
          {"build", build.build_type},
          {"version", build.version},
          {"git", build.git}};
}

double PeakRssMb() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;  // kB
  }
  return 0;
}

std::optional<std::string> RunCapture(const std::string& command) {
  FILE* p = popen(command.c_str(), "r");
  if (p == nullptr) return std::nullopt;
  std::string out;
  char buf[1 << 14];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  if (pclose(p) != 0) return std::nullopt;
  return out;
}

}  // namespace telemesh::harness
