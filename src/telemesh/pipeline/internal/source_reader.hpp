// Not the pipeline's API: the live sender's read-ahead of its source (pipeline/live.cpp), here so
// that its tests can reach it.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"

namespace telemesh::pipeline::internal {

// Reads the source one frame set ahead on its own thread, so that a source that works for its
// frames (a live simulator renders them) overlaps with the processing of the previous set instead
// of adding to it. Two buffers are swapped, never copied; the reader waits while its set is unread.
// With a `period` the reader also paces the source: set k is read no earlier than start + k period
// (a live source's capture rate), so a set is never read long before it is due.
class SourceReader {
 public:
  using Clock = std::chrono::steady_clock;
  explicit SourceReader(FrameSource& source, Clock::duration period = Clock::duration::zero())
      : source_(source), period_(period), start_(Clock::now()), thread_([this] { Run(); }) {}
  SourceReader(const SourceReader&) = delete;
  SourceReader& operator=(const SourceReader&) = delete;
  ~SourceReader() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

  // The next set into `out` (its old buffers go back to the reader); false at the end of the
  // source. `source_ms`: how long the source took for it; `waited_ms`: how long ago it was ready
  // (it waited that long for this call).
  Expected<bool> Next(FrameSet& out, double& source_ms, double* waited_ms = nullptr) {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [this] { return full_; });
    if (!result_) return Unexpected(result_.error());
    if (!*result_) return false;
    std::swap(out, buffer_);
    source_ms = source_ms_;
    if (waited_ms) {
      *waited_ms = std::chrono::duration<double, std::milli>(Clock::now() - ready_).count();
    }
    full_ = false;
    lock.unlock();
    cv_.notify_all();
    return true;
  }

 private:
  void Run() {
    for (std::int64_t k = 0;; ++k) {
      {
        std::unique_lock lock(mutex_);
        cv_.wait(lock, [this] { return stop_ || !full_; });
        if (period_ > Clock::duration::zero()) {
          cv_.wait_until(lock, start_ + period_ * k, [this] { return stop_; });
        }
        if (stop_) return;
      }
      const auto t0 = Clock::now();
      // Only this thread touches buffer_ while full_ is false.
      Expected<bool> more = source_.Next(buffer_);
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      {
        std::lock_guard lock(mutex_);
        result_ = std::move(more);
        source_ms_ = ms;
        ready_ = Clock::now();
        full_ = true;
      }
      cv_.notify_all();
      if (!result_ || !*result_) return;  // the end, or an error: nothing more to read
    }
  }

  FrameSource& source_;
  const Clock::duration period_;
  const Clock::time_point start_;
  std::mutex mutex_;
  std::condition_variable cv_;
  FrameSet buffer_;
  Expected<bool> result_ = false;
  double source_ms_ = 0;
  Clock::time_point ready_;
  bool full_ = false, stop_ = false;
  std::thread thread_;  // last: starts once the members above exist
};

}  // namespace telemesh::pipeline::internal
