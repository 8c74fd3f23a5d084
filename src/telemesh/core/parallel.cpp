#include "telemesh/core/parallel.hpp"

#include <thread>

#include <tbb/info.h>

namespace telemesh {

int HardwareThreads() {
  const int n = tbb::info::default_concurrency();
  return n > 0 ? n : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

Parallel::Parallel(int threads)
    : threads_(threads > 0 ? threads : HardwareThreads()),
      arena_(std::make_unique<tbb::task_arena>(threads_)) {}
Parallel::Parallel(Parallel&&) noexcept = default;
Parallel& Parallel::operator=(Parallel&&) noexcept = default;
Parallel::~Parallel() = default;

}  // namespace telemesh
