// What the CPU running the binary offers beyond the x86-64 baseline the build targets, for hot
// loops with variants compiled by __attribute__((target(...))) and chosen once at run time.
#pragma once

#include <cstdlib>

namespace telemesh {

// True on an x86-64 CPU (and OS) with AVX2, unless the environment variable TELEMESH_NO_AVX2 is
// set (tests set it to run the baseline copies); false elsewhere. Read once per process.
inline bool CpuHasAvx2() {
#if defined(__x86_64__) || defined(__i386__)
  static const bool has = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0 && std::getenv("TELEMESH_NO_AVX2") == nullptr;
  }();
  return has;
#else
  return false;
#endif
}

}  // namespace telemesh
