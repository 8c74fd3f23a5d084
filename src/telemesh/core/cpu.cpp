#include "telemesh/core/cpu.hpp"

#include <cstdlib>

namespace telemesh {

bool HasAvx2() {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  static const bool avx2 =
      __builtin_cpu_supports("avx2") != 0 && std::getenv("TELEMESH_NO_AVX2") == nullptr;
  return avx2;
#else
  return false;
#endif
}

}  // namespace telemesh
