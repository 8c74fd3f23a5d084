// The long scan tests' switches from the environment: TELEMESH_SCAN_LONG=1 for the full-length
// runs, TELEMESH_SCAN_OPT="key=value,..." to override settings when measuring variants without
// rebuilding.
#pragma once

#include <cstdlib>
#include <string>

namespace telemesh::pipeline::scan_env {

inline double Opt(const char* key, double fallback) {
  const char* v = std::getenv("TELEMESH_SCAN_OPT");
  if (v == nullptr) return fallback;
  const std::string s = std::string(",") + v;
  const std::string k = std::string(",") + key + "=";
  const std::size_t at = s.find(k);
  return at == std::string::npos ? fallback : std::atof(s.c_str() + at + k.size());
}

// A text setting from the same list ("profile=kinect-v1").
inline std::string OptText(const char* key, const std::string& fallback) {
  const char* v = std::getenv("TELEMESH_SCAN_OPT");
  if (v == nullptr) return fallback;
  const std::string s = std::string(",") + v;
  const std::string k = std::string(",") + key + "=";
  const std::size_t at = s.find(k);
  if (at == std::string::npos) return fallback;
  const std::size_t from = at + k.size();
  return s.substr(from, s.find(',', from) - from);
}

inline bool LongRuns() {
  const char* v = std::getenv("TELEMESH_SCAN_LONG");
  return v != nullptr && std::string(v) == "1";
}

}  // namespace telemesh::pipeline::scan_env
