// The CPU features hot loops dispatch on at run time. The build targets baseline x86-64 (SSE2);
// a loop with an AVX2 copy (GCC/clang `target("avx2")`) picks it when HasAvx2() holds.
#pragma once

namespace telemesh {

// True when the CPU runs AVX2 and the environment variable TELEMESH_NO_AVX2 is unset (tests set
// it to run the baseline paths). Read once per process.
bool HasAvx2();

}  // namespace telemesh
