// The CPU time this process has used, all threads together: on a shared machine it says what a
// piece of work costs even when other processes take the cores.
#pragma once

#include <ctime>

namespace telemesh {

// CPU time of the whole process (all threads) so far, in ms (CLOCK_PROCESS_CPUTIME_ID).
inline double ProcessCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

}  // namespace telemesh
