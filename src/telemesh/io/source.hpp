// One entry point for every RGB-D source telemesh reads: dataset folders, rig folders, organized
// point clouds. The format is detected from the path (docs/formats.md lists the rules);
// SourceOptions can force it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"

namespace telemesh::io {

struct SourceOptions {
  // "" detects the format; otherwise one of SourceFormats() ("tum", "7scenes", ...).
  std::string format;
  // Replaces the intrinsics the dataset gives or implies (for folders that carry none, e.g. TUM or
  // ICL-NUIM).
  std::optional<PinholeIntrinsics> intrinsics;
  // Replaces the depth scale (raw units per metre).
  std::optional<float> depth_units_per_m;
  bool load_color = true;
  bool load_masks = true;
  // TUM: the largest |t_rgb - t_depth| for an rgb/depth pair (as TUM's associate.py), and the
  // largest gap between ground-truth poses that is interpolated across.
  double tum_max_dt_s = 0.02;
  double gt_max_gap_s = 0.1;
};

// The formats OpenSource knows, by the names SourceOptions::format takes.
const std::vector<std::string>& SourceFormats();

// The format name detected for `path` ("rig-folder", "tum", "icl-nuim", "7scenes", "redwood",
// "opencv-xml", "pcd-organized"), or kNotFound / kUnsupported saying why none fits.
Expected<std::string> DetectSourceFormat(const std::filesystem::path& path);

// Opens `path` as a FrameSource. Every file list, pose and calibration is read and checked here, so
// a missing frame, a corrupt pose or a timestamp that goes backwards fails at open with an error
// naming the file; image files are decoded (and checked) frame by frame in Next().
Expected<std::unique_ptr<FrameSource>> OpenSource(const std::filesystem::path& path,
                                                  const SourceOptions& options = {});

// What a source knows about itself beyond the Rig (for `telemesh info` and logs).
struct SourceMeta {
  std::string format;
  std::int64_t frames = 0;
  bool has_ground_truth = false;  // FrameSet::T_world_rig_gt is filled (for at least some frames)
  std::int64_t frames_with_ground_truth = 0;
  bool has_color = false;
  bool has_masks = false;
  std::int64_t t_first_ns = 0, t_last_ns = 0;
  bool timestamps_synthesized = false;  // the dataset has none: frames are spaced at a nominal rate
  double nominal_rate_hz = 0;
  // Intrinsics as the dataset states them, when they differ from the rig's (ICL-NUIM's negative
  // fy).
  std::optional<PinholeIntrinsics> stated_intrinsics;
  std::vector<std::string> notes;  // conventions applied ("poses are camera-to-world", ...)
};

// OpenSource plus the meta data.
struct OpenedSource {
  std::unique_ptr<FrameSource> source;
  SourceMeta meta;
};
Expected<OpenedSource> OpenSourceWithMeta(const std::filesystem::path& path,
                                          const SourceOptions& options = {});

}  // namespace telemesh::io
