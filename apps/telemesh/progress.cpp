#include "progress.hpp"

#include <unistd.h>

#include <cstdio>

#include <fmt/format.h>

namespace telemesh::app {
namespace {
using Clock = std::chrono::steady_clock;
constexpr auto kTtyInterval = std::chrono::milliseconds(100);
constexpr auto kPlainInterval = std::chrono::seconds(5);
}  // namespace

Progress::Progress(std::string label, std::int64_t total, bool enabled)
    : label_(std::move(label)),
      total_(total),
      enabled_(enabled),
      tty_(isatty(STDERR_FILENO) == 1),
      start_(Clock::now()),
      last_draw_(start_) {}

Progress::~Progress() { Finish(); }

void Progress::Update(std::int64_t done) {
  done_ = done;
  if (!enabled_) return;
  const auto now = Clock::now();
  if (now - last_draw_ < (tty_ ? kTtyInterval : kPlainInterval)) return;
  last_draw_ = now;
  Draw(false);
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (enabled_) Draw(true);
}

void Progress::Draw(bool final_line) {
  const double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done_) / elapsed : 0.0;
  std::string text;
  if (total_ > 0) {
    const double frac = std::min(1.0, static_cast<double>(done_) / static_cast<double>(total_));
    const double eta = rate > 0 ? static_cast<double>(total_ - done_) / rate : 0.0;
    if (tty_) {
      constexpr int kWidth = 30;
      const int filled = static_cast<int>(frac * kWidth);
      text = fmt::format("\r{} [{}{}] {}/{} {:.0f}% {:.1f}/s eta {:.0f}s", label_,
                         std::string(filled, '#'), std::string(kWidth - filled, '.'), done_, total_,
                         100 * frac, rate, eta);
    } else {
      text = fmt::format("{}: {}/{} ({:.0f}%), {:.1f}/s, eta {:.0f}s\n", label_, done_, total_,
                         100 * frac, rate, eta);
    }
  } else {
    text = tty_ ? fmt::format("\r{}: {} done, {:.1f}/s", label_, done_, rate)
                : fmt::format("{}: {} done, {:.1f}/s\n", label_, done_, rate);
  }
  if (tty_ && final_line) text += "\n";
  std::fputs(text.c_str(), stderr);
  std::fflush(stderr);
}

}  // namespace telemesh::app
