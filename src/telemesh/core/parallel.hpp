// The one parallel seam (after Open3D's ParallelFor): TBB algorithms run inside a task_arena whose
// size the caller chooses (the CLI's --threads). No threads are spawned per call and no
// process-wide state is set.
#pragma once

#include <cstdint>
#include <memory>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

namespace telemesh {

class Parallel {
 public:
  // threads <= 0: every hardware thread.
  explicit Parallel(int threads = 0);
  Parallel(Parallel&&) noexcept;
  Parallel& operator=(Parallel&&) noexcept;
  ~Parallel();

  int threads() const { return threads_; }

  // Calls body(begin, end) on disjoint chunks covering [begin, end), at least `grain` long except
  // the last. Thread-safety: body runs concurrently on different chunks.
  template <typename Body>
  void For(std::int64_t begin, std::int64_t end, std::int64_t grain, Body&& body) const {
    if (end <= begin) return;
    if (threads_ == 1) {
      body(begin, end);
      return;
    }
    arena_->execute([&] {
      tbb::parallel_for(
          tbb::blocked_range<std::int64_t>(begin, end, grain > 0 ? grain : 1),
          [&](const tbb::blocked_range<std::int64_t>& r) { body(r.begin(), r.end()); });
    });
  }

  // Folds chunks: partial = body(begin, end, partial) on each chunk from `identity`, then
  // combine(a, b) pairwise. combine must be associative; the result is deterministic only if it is
  // also exact (integers, max, ...).
  template <typename T, typename Body, typename Combine>
  T Reduce(std::int64_t begin, std::int64_t end, std::int64_t grain, T identity, Body&& body,
           Combine&& combine) const {
    if (end <= begin) return identity;
    if (threads_ == 1) return body(begin, end, identity);
    T result = identity;
    arena_->execute([&] {
      result = tbb::parallel_reduce(
          tbb::blocked_range<std::int64_t>(begin, end, grain > 0 ? grain : 1), identity,
          [&](const tbb::blocked_range<std::int64_t>& r, T partial) {
            return body(r.begin(), r.end(), partial);
          },
          combine);
    });
    return result;
  }

  // Runs f inside the arena, so that TBB algorithms f calls use this pool's threads.
  template <typename F>
  auto Execute(F&& f) const {
    return arena_->execute(std::forward<F>(f));
  }

 private:
  int threads_ = 1;
  std::unique_ptr<tbb::task_arena> arena_;
};

// Number of hardware threads of this machine.
int HardwareThreads();

}  // namespace telemesh
