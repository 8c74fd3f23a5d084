// Recording any FrameSource into a rig folder (lossless 16-bit PNG depth), and replaying a source
// at its recorded rate or as fast as it reads, optionally skipping frames that fail to decode.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/io/rig_folder.hpp"

namespace telemesh::io {

struct RecordStats {
  std::int64_t frame_sets = 0;
  std::int64_t frames = 0;
};

// Reads `source` to its end (or `max_frame_sets`, -1 = all) and writes every frame set into a rig
// folder at `dir`. Ground-truth poses (FrameSet::T_world_rig_gt) go to the folder's
// groundtruth.txt.
Expected<RecordStats> RecordToRigFolder(FrameSource& source, const std::filesystem::path& dir,
                                        const RigFolderWriteOptions& options = {},
                                        std::int64_t max_frame_sets = -1);

struct ReplayOptions {
  bool realtime =
      false;           // pace Next() to the recorded timestamps (t_ns) instead of returning at once
  double speed = 1.0;  // with realtime: 2 = twice as fast
  bool skip_bad = false;          // report frames that fail to read and carry on (see bad_frames())
  int max_consecutive_bad = 100;  // with skip_bad: give up after this many failures in a row
};

// A frame that could not be read: its position in the stream (frame sets delivered plus failures
// before it) and the error.
struct BadFrame {
  std::int64_t position = 0;
  Error error;
};

// Wraps a source. Thread-safety: one caller at a time, like every FrameSource. Pacing sleeps the
// calling thread.
class ReplaySource final : public FrameSource {
 public:
  ReplaySource(std::unique_ptr<FrameSource> inner, const ReplayOptions& options);

  const Rig& rig() const override { return inner_->rig(); }
  Expected<bool> Next(FrameSet& out) override;
  std::int64_t size() const override { return inner_->size(); }
  std::string Describe() const override;

  const std::vector<BadFrame>& bad_frames() const { return bad_; }

 private:
  std::unique_ptr<FrameSource> inner_;
  ReplayOptions options_;
  std::vector<BadFrame> bad_;
  std::int64_t position_ = 0;
  std::size_t folder_next_ = 0;  // when inner_ is a RigFolderSource
  bool started_ = false;
  std::int64_t t0_ns_ = 0;
  std::chrono::steady_clock::time_point wall0_;
};

}  // namespace telemesh::io
