// The project's multi-camera rig folder (docs/formats.md): rig.json, frames.csv and per-sensor
// image folders. The simulator writes it, recordings write it, and it reads back as a FrameSource.
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"

namespace telemesh::io {

struct RigFolderWriteOptions {
  std::string depth_format =
      "png";  // "png" (16-bit gray PNG) or "zstd" (.depth.zst, io/depth_zstd.hpp)
  std::string color_extension = ".jpg";  // ".jpg" or ".png"
  int jpeg_quality = 90;
  int png_level = 1;   // zlib level for depth and masks (1: fast enough for live recording)
  int zstd_level = 1;  // with depth_format "zstd"
};

// imu.csv (docs/formats.md): an optional first line "# T_rig_imu tx ty tz qx qy qz qw" (the IMU's
// extrinsics), the header line kImuCsvHeader, then one sample per line, times never going back.
inline constexpr const char* kImuCsvHeader = "t_ns,ax,ay,az,gx,gy,gz";
struct ImuCsv {
  std::optional<Transform3d> T_rig_imu;
  std::vector<ImuSample> samples;
};
// The file's first lines (extrinsics when given, header).
std::string ImuCsvHead(const std::optional<Transform3d>& T_rig_imu);
// One line per sample, shortest round-trip decimals (reading gives the same doubles).
std::string FormatImuCsv(std::span<const ImuSample> samples);
// Errors name the file, line and field.
Expected<ImuCsv> ReadImuCsv(const std::filesystem::path& file);
// The same from text; errors name `name` as the file.
Expected<ImuCsv> ParseImuCsv(std::string_view text, std::string_view name);

// Writes frames into a rig folder. Create() writes rig.json at once; each Write() writes the images
// of one frame and appends its line to frames.csv (flushed, so a crash loses at most the frame
// being written). A frame set with a ground-truth pose also appends it to groundtruth.txt (TUM: the
// set's time, T_world_rig); one with IMU samples appends them to imu.csv.
class RigFolderWriter {
 public:
  static Expected<RigFolderWriter> Create(const std::filesystem::path& dir, const Rig& rig,
                                          const RigFolderWriteOptions& options = {});
  RigFolderWriter(RigFolderWriter&&) noexcept;
  RigFolderWriter& operator=(RigFolderWriter&&) noexcept;
  ~RigFolderWriter();

  // Writes frame `frame_index` of sensor frame.sensor_id (depth, colour if present, mask if
  // present).
  Status Write(std::int64_t frame_index, const RGBDFrame& frame);
  // Writes every frame of the set at set.index, its T_world_rig_gt if it has one, and its IMU
  // samples.
  Status Write(const FrameSet& set);
  // Flushes and closes frames.csv.
  Status Close();
  const std::filesystem::path& dir() const { return dir_; }
  // Bytes of the image files written so far (not rig.json, frames.csv or groundtruth.txt).
  std::uint64_t image_bytes() const { return image_bytes_; }

 private:
  RigFolderWriter() = default;
  void Count(const std::filesystem::path& file);
  std::filesystem::path dir_;
  Rig rig_;
  RigFolderWriteOptions options_;
  std::FILE* index_ = nullptr;
  std::FILE* gt_ = nullptr;   // groundtruth.txt, opened at the first pose
  std::FILE* imu_ = nullptr;  // imu.csv, opened at the first sample
  std::uint64_t image_bytes_ = 0;
};

// One line of frames.csv.
struct RigFolderEntry {
  std::int64_t frame_index = 0;
  std::uint32_t sensor_id = 0;
  std::int64_t t_capture_ns = 0;
  std::string depth, color, mask;  // paths relative to the folder; color and mask may be empty
};

// Reads a rig folder as a FrameSource: frame sets in frame-index order, each with the frames of
// every sensor that has that index (a missing camera is simply absent from the set), and, when the
// folder has an imu.csv, the samples since the previous set (rig().T_rig_imu from its first line).
class RigFolderSource final : public FrameSource {
 public:
  static Expected<std::unique_ptr<RigFolderSource>> Open(const std::filesystem::path& dir);

  const Rig& rig() const override { return rig_; }
  Expected<bool> Next(FrameSet& out) override;
  std::int64_t size() const override { return static_cast<std::int64_t>(frame_starts_.size()); }
  std::string Describe() const override;

  // Random access: frame set `i` in [0, size()).
  Status Read(std::size_t i, FrameSet& out) const;
  const std::vector<RigFolderEntry>& entries() const { return entries_; }
  const std::filesystem::path& dir() const { return dir_; }
  // Frame sets that have a pose in groundtruth.txt (0 without the file).
  std::int64_t frames_with_ground_truth() const { return gt_frames_; }

 private:
  std::filesystem::path dir_;
  Rig rig_;
  std::vector<RigFolderEntry> entries_;
  std::vector<std::optional<Transform3d>> gt_;  // per frame set, from groundtruth.txt
  std::int64_t gt_frames_ = 0;
  std::vector<std::size_t> frame_starts_;  // index into entries_ of each frame set's first entry
  std::vector<ImuSample> imu_;
  std::vector<std::size_t> imu_starts_;  // per frame set: its first sample in imu_ (+ one end)
  std::size_t next_ = 0;
};

}  // namespace telemesh::io
