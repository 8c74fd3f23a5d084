#include "telemesh/io/replay.hpp"

#include <thread>

#include <fmt/format.h>

namespace telemesh::io {

Expected<RecordStats> RecordToRigFolder(FrameSource& source, const std::filesystem::path& dir,
                                        const RigFolderWriteOptions& options,
                                        std::int64_t max_frame_sets) {
  TELEMESH_ASSIGN_OR_RETURN(RigFolderWriter writer,
                            RigFolderWriter::Create(dir, source.rig(), options));
  RecordStats stats;
  FrameSet set;
  while (max_frame_sets < 0 || stats.frame_sets < max_frame_sets) {
    TELEMESH_ASSIGN_OR_RETURN(bool more, source.Next(set));
    if (!more) break;
    // Frame indices in the folder are the stream positions, so a replay yields the same sequence.
    set.index = stats.frame_sets;
    TELEMESH_RETURN_IF_ERROR(writer.Write(set));
    ++stats.frame_sets;
    stats.frames += static_cast<std::int64_t>(set.frames.size());
  }
  TELEMESH_RETURN_IF_ERROR(writer.Close());
  return stats;
}

ReplaySource::ReplaySource(std::unique_ptr<FrameSource> inner, const ReplayOptions& options)
    : inner_(std::move(inner)), options_(options) {}

std::string ReplaySource::Describe() const {
  return fmt::format("{}{}{}", inner_->Describe(),
                     options_.realtime ? fmt::format(", real time x{}", options_.speed) : "",
                     options_.skip_bad ? ", skipping bad frames" : "");
}

Expected<bool> ReplaySource::Next(FrameSet& out) {
  int consecutive = 0;
  // RigFolderSource::Next stays on a frame that fails; read it by index so a bad frame can be
  // passed over.
  auto* folder = dynamic_cast<RigFolderSource*>(inner_.get());
  while (true) {
    Expected<bool> r = false;
    if (folder) {
      if (folder_next_ >= static_cast<std::size_t>(folder->size())) return false;
      const Status st = folder->Read(folder_next_++, out);
      if (st)
        r = true;
      else
        r = Unexpected(st.error());
    } else {
      r = inner_->Next(out);
    }
    const std::int64_t position = position_++;
    if (r) {
      if (!*r) return false;
      break;
    }
    if (!options_.skip_bad) return Unexpected(std::move(r).error());
    bad_.push_back({position, r.error()});
    if (++consecutive >= options_.max_consecutive_bad) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{} bad frames in a row, the last: {}",
                                                        consecutive, bad_.back().error.message));
    }
  }
  if (options_.realtime && options_.speed > 0) {
    const auto now = std::chrono::steady_clock::now();
    if (!started_) {
      started_ = true;
      t0_ns_ = out.t_ns;
      wall0_ = now;
    } else {
      const double due_ns = static_cast<double>(out.t_ns - t0_ns_) / options_.speed;
      const auto due = wall0_ + std::chrono::nanoseconds(static_cast<std::int64_t>(due_ns));
      if (due > now) std::this_thread::sleep_until(due);
    }
  }
  return true;
}

}  // namespace telemesh::io
