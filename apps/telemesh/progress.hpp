// Progress of long offline work on stderr: a redrawn bar on a terminal, a plain line every few
// seconds otherwise (logs, CI). Thread-safety: call Update from one thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace telemesh::app {

class Progress {
 public:
  // total <= 0: unknown total (counts only).
  Progress(std::string label, std::int64_t total, bool enabled = true);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void Update(std::int64_t done);
  void Finish();

 private:
  void Draw(bool final_line);

  std::string label_;
  std::int64_t total_;
  std::int64_t done_ = 0;
  bool enabled_;
  bool tty_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace telemesh::app
