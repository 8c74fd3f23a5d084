#include "telemesh/io/datasets.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/text_util.hpp"
#include "telemesh/io/trajectory.hpp"

namespace telemesh::io {
namespace fs = std::filesystem;
namespace {

constexpr double kNominalHz =
    30.0;  // Kinect-class sensors; used where a dataset stores no timestamps

std::int64_t NominalTime(std::size_t index) {
  return static_cast<std::int64_t>(std::llround(static_cast<double>(index) * 1e9 / kNominalHz));
}

enum class MaskKind { kPng, kJpegThreshold };

struct FrameFiles {
  fs::path depth, color, mask;
  std::int64_t t_ns = 0;
  std::optional<Transform3d> T_world_cam;
};

// Every dataset layout reduces to a list of per-frame files with one sensor: this reads them.
class FileListSource final : public IndexedSource {
 public:
  FileListSource(std::string describe, Rig rig, std::vector<FrameFiles> frames, MaskKind mask_kind)
      : describe_(std::move(describe)),
        rig_(std::move(rig)),
        frames_(std::move(frames)),
        mask_kind_(mask_kind) {}

  const Rig& rig() const override { return rig_; }
  std::int64_t size() const override { return static_cast<std::int64_t>(frames_.size()); }
  std::string Describe() const override { return describe_; }

  Expected<bool> Next(FrameSet& out) override {
    if (next_ >= frames_.size()) return false;
    // Move on even when the frame is bad, so a caller that skips bad frames (ReplaySource) gets the
    // next one.
    const std::size_t i = next_++;
    TELEMESH_RETURN_IF_ERROR(Read(i, out));
    return true;
  }

  Status Read(std::size_t i, FrameSet& out) const override {
    if (i >= frames_.size())
      return MakeError(ErrorCode::kOutOfRange, fmt::format("frame {} of {}", i, frames_.size()));
    const FrameFiles& f = frames_[i];
    const SensorCalibration& cal = rig_.sensors[0];
    out.index = static_cast<std::int64_t>(i);
    out.t_ns = f.t_ns;
    out.T_world_rig_gt = f.T_world_cam;
    out.frames.resize(1);
    RGBDFrame& fr = out.frames[0];
    fr.sensor_id = 0;
    fr.t_capture_ns = f.t_ns;
    TELEMESH_RETURN_IF_ERROR(ReadDepthImageInto(f.depth, fr.depth.raw));
    fr.depth.units_per_m = cal.depth_units_per_m;
    const PinholeIntrinsics& dk = cal.depth_camera.intrinsics;
    if (fr.depth.width() != dk.width || fr.depth.height() != dk.height) {
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("{}: depth is {} x {}, but the sequence is {} x {}", f.depth.string(),
                      fr.depth.width(), fr.depth.height(), dk.width, dk.height));
    }
    if (f.color.empty()) {
      fr.color = ColorImage();
    } else {
      TELEMESH_RETURN_IF_ERROR(ReadColorImageInto(f.color, fr.color));
      const PinholeIntrinsics& ck = cal.color_camera.intrinsics;
      if (fr.color.width() != ck.width || fr.color.height() != ck.height) {
        return MakeError(
            ErrorCode::kCorrupt,
            fmt::format("{}: colour is {} x {}, but the sequence is {} x {}", f.color.string(),
                        fr.color.width(), fr.color.height(), ck.width, ck.height));
      }
    }
    if (f.mask.empty()) {
      fr.mask = MaskImage();
    } else {
      if (mask_kind_ == MaskKind::kPng) {
        TELEMESH_ASSIGN_OR_RETURN(fr.mask, ReadMaskPng(f.mask));
      } else {
        // JPEG masks are lossy: threshold at half intensity (the artefacts stay far from 128).
        TELEMESH_RETURN_IF_ERROR(ReadColorImageInto(f.mask, mask_scratch_));
        const ColorImage& m = mask_scratch_;
        fr.mask.Resize(m.width(), m.height());
        for (std::size_t p = 0; p < m.size(); ++p)
          fr.mask.data()[p] = m.data()[p].r >= 128 ? 255 : 0;
      }
      if (fr.mask.width() != fr.depth.width() || fr.mask.height() != fr.depth.height()) {
        return MakeError(
            ErrorCode::kCorrupt,
            fmt::format("{}: mask is {} x {}, depth is {} x {}", f.mask.string(), fr.mask.width(),
                        fr.mask.height(), fr.depth.width(), fr.depth.height()));
      }
    }
    return {};
  }

 private:
  std::string describe_;
  Rig rig_;
  std::vector<FrameFiles> frames_;
  MaskKind mask_kind_;
  std::size_t next_ = 0;
  mutable ColorImage mask_scratch_;  // decoded JPEG mask, reused (Read is logically const)
};

Expected<std::vector<std::string>> ListNames(const fs::path& dir) {
  std::error_code ec;
  std::vector<std::string> names;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    names.push_back(it->path().filename().string());
  }
  if (ec)
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot list: {}", dir.string(), ec.message()));
  std::sort(names.begin(), names.end());
  return names;
}

// Width and height of an image file from its header (the first frame fixes the sequence's size).
Expected<std::pair<int, int>> DepthSize(const fs::path& p) {
  TELEMESH_ASSIGN_OR_RETURN(auto img, ReadDepthImage(p));
  return std::pair<int, int>(img.width(), img.height());
}
Expected<std::pair<int, int>> ColorSize(const fs::path& p) {
  TELEMESH_ASSIGN_OR_RETURN(auto img, ReadColorImage(p));
  return std::pair<int, int>(img.width(), img.height());
}

// One sensor from the first frame's image sizes and the dataset's intrinsics (or the caller's
// override).
Expected<Rig> MakeRig(const FrameFiles& first, PinholeIntrinsics k, const SourceOptions& opt,
                      float units_per_m, SourceMeta& meta) {
  TELEMESH_ASSIGN_OR_RETURN(auto dsize, DepthSize(first.depth));
  if (opt.intrinsics) k = *opt.intrinsics;
  if (k.width == 0) {
    k.width = dsize.first;
    k.height = dsize.second;
  }
  if (k.width != dsize.first || k.height != dsize.second) {
    return MakeError(
        ErrorCode::kCorrupt,
        fmt::format("{}: depth is {} x {}, but the intrinsics are for {} x {}",
                    first.depth.string(), dsize.first, dsize.second, k.width, k.height));
  }
  SensorCalibration s;
  s.name = "cam0";
  s.depth_camera.intrinsics = k;
  s.color_camera = s.depth_camera;
  s.depth_units_per_m = opt.depth_units_per_m.value_or(units_per_m);
  if (!first.color.empty()) {
    TELEMESH_ASSIGN_OR_RETURN(auto csize, ColorSize(first.color));
    if (csize != dsize) {
      // Scaled depth intrinsics: right for a registered sensor with a different resolution,
      // approximate else.
      PinholeIntrinsics& ck = s.color_camera.intrinsics;
      const double sx = static_cast<double>(csize.first) / dsize.first;
      const double sy = static_cast<double>(csize.second) / dsize.second;
      ck.width = csize.first;
      ck.height = csize.second;
      ck.fx *= sx;
      ck.fy *= sy;
      ck.cx = (ck.cx + 0.5) * sx - 0.5;
      ck.cy = (ck.cy + 0.5) * sy - 0.5;
      meta.notes.push_back(
          fmt::format("colour is {} x {}: its intrinsics are the depth intrinsics scaled",
                      csize.first, csize.second));
    }
  }
  Rig rig;
  rig.sensors.push_back(s);
  TELEMESH_RETURN_IF_ERROR(rig.Validate());
  return rig;
}

void FillMeta(const std::vector<FrameFiles>& frames, SourceMeta& meta) {
  meta.frames = static_cast<std::int64_t>(frames.size());
  for (const FrameFiles& f : frames) {
    if (f.T_world_cam) ++meta.frames_with_ground_truth;
    if (!f.color.empty()) meta.has_color = true;
    if (!f.mask.empty()) meta.has_masks = true;
  }
  meta.has_ground_truth = meta.frames_with_ground_truth > 0;
  if (!frames.empty()) {
    meta.t_first_ns = frames.front().t_ns;
    meta.t_last_ns = frames.back().t_ns;
  }
}

Expected<OpenedSource> Finish(std::string format, const fs::path& path,
                              std::vector<FrameFiles> frames, Rig rig, SourceMeta meta,
                              MaskKind mask_kind, const SourceOptions& opt) {
  if (frames.empty())
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no frames found", path.string()));
  if (!opt.load_color)
    for (FrameFiles& f : frames) f.color.clear();
  if (!opt.load_masks)
    for (FrameFiles& f : frames) f.mask.clear();
  meta.format = format;
  FillMeta(frames, meta);
  const std::string describe =
      fmt::format("{} {}, {} frames", format, path.string(), frames.size());
  OpenedSource out;
  out.meta = std::move(meta);
  out.source =
      std::make_unique<FileListSource>(describe, std::move(rig), std::move(frames), mask_kind);
  return out;
}

Error Missing(const fs::path& p, const std::string& why) {
  return Error{ErrorCode::kNotFound, fmt::format("{}: missing ({})", p.string(), why)};
}

Expected<Eigen::Matrix4d> ReadMatrix4(const fs::path& p) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(p, 1 << 16));
  std::vector<double> v;
  for (std::string_view t : SplitWhitespace(text)) {
    double d;
    if (!ParseNumber(t, d) || !std::isfinite(d)) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: '{}' is not a number", p.string(), t));
    }
    v.push_back(d);
  }
  if (v.size() != 16) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {} numbers, expected a 4x4 matrix (16)",
                                                      p.string(), v.size()));
  }
  Eigen::Matrix4d m;
  for (int k = 0; k < 16; ++k) m(k / 4, k % 4) = v[static_cast<std::size_t>(k)];
  return m;
}

Expected<Transform3d> PoseFromMatrix(const Eigen::Matrix4d& m, const fs::path& p) {
  auto T = Transform3d::FromMatrixChecked(m, 1e-3);
  if (!T) return Unexpected(T.error().WithContext(p.string()));
  return *T;
}

// ICL-NUIM renders with fy < 0 (its y axis points up). With p_icl = F p_std, F = diag(1, -1, 1), a
// camera with fy > 0 sees the same pixels; mirroring the world too (p_w' = F p_w) keeps every pose
// a proper rotation: T' = F T F. Relative poses between frames are unchanged up to that mirror, so
// fusion is consistent.
void ApplyIclFlip(std::vector<FrameFiles>& frames, PinholeIntrinsics& k, SourceMeta& meta) {
  if (k.fy >= 0) return;
  meta.stated_intrinsics = k;
  k.fy = -k.fy;
  const Eigen::Matrix3d F = Eigen::Vector3d(1, -1, 1).asDiagonal();
  for (FrameFiles& f : frames) {
    if (!f.T_world_cam) continue;
    f.T_world_cam = Transform3d::FromRt(F * f.T_world_cam->R * F, F * f.T_world_cam->t);
  }
  meta.notes.push_back(
      "ICL-NUIM fy < 0: the rig uses |fy| and the ground-truth world is mirrored in y (T' = F T F, "
      "F = diag(1,-1,1)), so poses stay proper rotations");
}

PinholeIntrinsics IclDefault() { return {0, 0, 481.20, -480.0, 319.5, 239.5}; }

// "stamp file" lines of TUM's rgb.txt / depth.txt.
struct Stamped {
  std::int64_t t_ns;
  std::string file;
};

Expected<std::vector<Stamped>> ReadStampedList(const fs::path& p) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(p, std::uint64_t{1} << 28));
  std::vector<Stamped> out;
  const auto lines = SplitLines(text);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string_view line = Trim(lines[i]);
    if (line.empty() || line.front() == '#') continue;
    const auto tok = SplitWhitespace(line);
    Stamped s;
    if (tok.size() != 2 || !ParseSecondsToNs(tok[0], s.t_ns)) {
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("{}:{}: expected 'timestamp filename', found '{}'", p.string(), i + 1, line));
    }
    if (!out.empty() && s.t_ns < out.back().t_ns) {
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("{}:{}: timestamp {} goes backwards (previous line has {})", p.string(),
                      i + 1, tok[0],
                      fmt::format("{:.6f}", static_cast<double>(out.back().t_ns) * 1e-9)));
    }
    s.file = std::string(tok[1]);
    if (s.file.find("..") != std::string::npos || s.file.front() == '/') {
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("{}:{}: '{}' is not a path inside the folder", p.string(), i + 1, s.file));
    }
    out.push_back(std::move(s));
  }
  return out;
}

PinholeIntrinsics TumDefault(const fs::path& dir, SourceMeta& meta) {
  // TUM's published calibrations of its three Kinects; the ROS default where the folder name says
  // none.
  const std::string name = fs::absolute(dir).lexically_normal().string();
  if (name.find("freiburg1") != std::string::npos) return {0, 0, 517.3, 516.5, 318.6, 255.3};
  if (name.find("freiburg2") != std::string::npos) return {0, 0, 520.9, 521.0, 325.1, 249.7};
  if (name.find("freiburg3") != std::string::npos) return {0, 0, 535.4, 539.2, 320.1, 247.6};
  meta.notes.push_back(
      "no freiburg1/2/3 in the folder name: default intrinsics 525, 525, 319.5, 239.5");
  return {0, 0, 525.0, 525.0, 319.5, 239.5};
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// TUM

Expected<OpenedSource> OpenTumFolder(const fs::path& dir, const SourceOptions& opt, bool icl) {
  SourceMeta meta;
  std::vector<FrameFiles> frames;
  PinholeIntrinsics k;
  std::vector<TimedPose> gt;
  if (!icl) {
    TELEMESH_ASSIGN_OR_RETURN(auto rgb, ReadStampedList(dir / "rgb.txt"));
    TELEMESH_ASSIGN_OR_RETURN(auto depth, ReadStampedList(dir / "depth.txt"));
    const auto max_dt = static_cast<std::int64_t>(opt.tum_max_dt_s * 1e9);
    std::size_t unmatched = 0;
    for (const Stamped& d : depth) {
      // Nearest colour timestamp (both lists are sorted).
      auto it = std::lower_bound(rgb.begin(), rgb.end(), d.t_ns,
                                 [](const Stamped& s, std::int64_t t) { return s.t_ns < t; });
      const Stamped* best = nullptr;
      if (it != rgb.end()) best = &*it;
      if (it != rgb.begin() && (!best || d.t_ns - (it - 1)->t_ns < best->t_ns - d.t_ns))
        best = &*(it - 1);
      if (!best || std::llabs(best->t_ns - d.t_ns) > max_dt) {
        ++unmatched;
        continue;
      }
      FrameFiles f;
      f.depth = dir / d.file;
      f.color = dir / best->file;
      f.t_ns = d.t_ns;
      frames.push_back(std::move(f));
    }
    if (unmatched > 0) {
      meta.notes.push_back(
          fmt::format("{} depth frame(s) without a colour frame within {} s were dropped",
                      unmatched, opt.tum_max_dt_s));
    }
    if (IsFile(dir / "groundtruth.txt")) {
      TELEMESH_ASSIGN_OR_RETURN(gt, ReadTumTrajectory(dir / "groundtruth.txt"));
      const auto gap = static_cast<std::int64_t>(opt.gt_max_gap_s * 1e9);
      for (FrameFiles& f : frames) f.T_world_cam = InterpolatePose(gt, f.t_ns, gap);
      meta.notes.push_back(
          "groundtruth.txt: camera-to-world, interpolated at the depth timestamps");
    }
    k = TumDefault(dir, meta);
  } else {
    // ICL-NUIM TUM-compatible: associations.txt "t_depth depth t_rgb rgb" and a *.gt.freiburg
    // trajectory whose first column is the frame number.
    TELEMESH_ASSIGN_OR_RETURN(std::string text,
                              ReadFileText(dir / "associations.txt", std::uint64_t{1} << 28));
    const auto lines = SplitLines(text);
    for (std::size_t i = 0; i < lines.size(); ++i) {
      const auto tok = SplitWhitespace(Trim(lines[i]));
      if (tok.empty() || tok[0].front() == '#') continue;
      FrameFiles f;
      if (tok.size() != 4 || !ParseSecondsToNs(tok[0], f.t_ns)) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("{}:{}: expected 't_depth depth t_rgb rgb'",
                                     (dir / "associations.txt").string(), i + 1));
      }
      if (!frames.empty() && f.t_ns < frames.back().t_ns) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("{}:{}: timestamp {} goes backwards",
                                     (dir / "associations.txt").string(), i + 1, tok[0]));
      }
      f.depth = dir / std::string(tok[1]);
      f.color = dir / std::string(tok[3]);
      frames.push_back(std::move(f));
    }
    TELEMESH_ASSIGN_OR_RETURN(auto names, ListNames(dir));
    for (const std::string& n : names) {
      if (n.ends_with(".gt.freiburg")) {
        TELEMESH_ASSIGN_OR_RETURN(gt, ReadTumTrajectory(dir / n));
        break;
      }
    }
    for (FrameFiles& f : frames) f.T_world_cam = InterpolatePose(gt, f.t_ns, 0);
    // ICL's frame numbers are not seconds: space the frames at 30 Hz.
    for (std::size_t i = 0; i < frames.size(); ++i) frames[i].t_ns = NominalTime(i);
    meta.timestamps_synthesized = true;
    meta.nominal_rate_hz = kNominalHz;
    k = IclDefault();
  }
  for (const FrameFiles& f : frames) {
    if (!IsFile(f.depth)) return Unexpected(Missing(f.depth, "listed in the frame list"));
    if (!IsFile(f.color)) return Unexpected(Missing(f.color, "listed in the frame list"));
  }
  if (opt.intrinsics) k = *opt.intrinsics;
  if (icl) ApplyIclFlip(frames, k, meta);
  if (frames.empty())
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no frames found", dir.string()));
  TELEMESH_ASSIGN_OR_RETURN(Rig rig, MakeRig(frames.front(), k, opt, 5000.0f, meta));
  return Finish(icl ? "icl-nuim" : "tum", dir, std::move(frames), std::move(rig), std::move(meta),
                MaskKind::kPng, opt);
}

// ------------------------------------------------------------------------------------------------
// 7-Scenes

Expected<OpenedSource> Open7ScenesFolder(const fs::path& dir, const SourceOptions& opt) {
  SourceMeta meta;
  TELEMESH_ASSIGN_OR_RETURN(auto names, ListNames(dir));
  struct Have {
    bool depth = false, pose = false;
    std::string color;
  };
  std::map<std::int64_t, Have> by_index;
  for (const std::string& n : names) {
    if (!n.starts_with("frame-")) continue;
    const std::size_t dot = n.find('.');
    if (dot == std::string::npos) continue;
    std::int64_t idx = 0;
    if (!ParseNumber(std::string_view(n).substr(6, dot - 6), idx) || idx < 0) continue;
    const std::string_view kind = std::string_view(n).substr(dot + 1);
    if (kind == "depth.png")
      by_index[idx].depth = true;
    else if (kind == "pose.txt")
      by_index[idx].pose = true;
    else if (kind == "color.jpg" || kind == "color.png")
      by_index[idx].color = n;
  }
  if (by_index.empty())
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("{}: no frame-XXXXXX.* files", dir.string()));
  const bool any_color = std::any_of(by_index.begin(), by_index.end(),
                                     [](const auto& kv) { return !kv.second.color.empty(); });
  std::vector<FrameFiles> frames;
  const std::int64_t first = by_index.begin()->first;
  std::int64_t expect = first;
  for (const auto& [idx, have] : by_index) {
    const std::string stem = fmt::format("frame-{:06d}", idx);
    if (idx != expect) {
      return MakeError(ErrorCode::kNotFound,
                       fmt::format("{}: frame-{:06d} is missing (frames {} and {} exist)",
                                   dir.string(), expect, expect - 1, idx));
    }
    ++expect;
    if (!have.depth)
      return Unexpected(
          Missing(dir / (stem + ".depth.png"), fmt::format("frame {} has other files", idx)));
    if (!have.pose)
      return Unexpected(
          Missing(dir / (stem + ".pose.txt"), fmt::format("frame {} has other files", idx)));
    if (any_color && have.color.empty()) {
      return Unexpected(Missing(dir / (stem + ".color.jpg"), "other frames have colour"));
    }
    FrameFiles f;
    f.depth = dir / (stem + ".depth.png");
    if (!have.color.empty()) f.color = dir / have.color;
    f.t_ns = NominalTime(static_cast<std::size_t>(idx - first));
    const fs::path pose = dir / (stem + ".pose.txt");
    TELEMESH_ASSIGN_OR_RETURN(Eigen::Matrix4d m, ReadMatrix4(pose));
    TELEMESH_ASSIGN_OR_RETURN(f.T_world_cam, PoseFromMatrix(m, pose));
    frames.push_back(std::move(f));
  }
  PinholeIntrinsics k{0, 0, 585.0, 585.0, 320.0, 240.0};
  const fs::path kp = dir / "camera-intrinsics.txt";
  if (IsFile(kp)) {
    TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(kp, 1 << 16));
    std::vector<double> v;
    for (std::string_view line : SplitLines(text)) {
      for (std::string_view t : SplitWhitespace(Trim(line))) {
        double d;
        if (!ParseNumber(t, d) || !std::isfinite(d)) {
          return MakeError(ErrorCode::kCorrupt,
                           fmt::format("{}: '{}' is not a number", kp.string(), t));
        }
        v.push_back(d);
      }
    }
    if (v.size() != 9) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: {} numbers, expected a 3x3 matrix", kp.string(), v.size()));
    }
    k = {0, 0, v[0], v[4], v[2], v[5]};
  } else {
    meta.notes.push_back("no camera-intrinsics.txt: 7-Scenes nominal 585, 585, 320, 240");
  }
  meta.timestamps_synthesized = true;
  meta.nominal_rate_hz = kNominalHz;
  meta.notes.push_back("pose.txt: camera-to-world 4x4 (p_world = T p_cam)");
  if (any_color)
    meta.notes.push_back(
        "7-Scenes colour is not registered to depth: colour uses the depth camera (approximate)");
  TELEMESH_ASSIGN_OR_RETURN(Rig rig, MakeRig(frames.front(), k, opt, 1000.0f, meta));
  return Finish("7scenes", dir, std::move(frames), std::move(rig), std::move(meta), MaskKind::kPng,
                opt);
}

// ------------------------------------------------------------------------------------------------
// Redwood

namespace {

bool IsImageName(const std::string& n) {
  std::string e = fs::path(n).extension().string();
  std::transform(e.begin(), e.end(), e.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e == ".png" || e == ".jpg" || e == ".jpeg" || e == ".tif" || e == ".tiff" || e == ".pgm" ||
         e == ".ppm";
}

// Open3D's PinholeCameraIntrinsic JSON: width, height, intrinsic_matrix (3x3, column-major).
Expected<PinholeIntrinsics> ReadOpen3dIntrinsics(const fs::path& p) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(p, 1 << 20));
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded())
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not valid JSON", p.string()));
  auto bad = [&](const char* what) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {}", p.string(), what));
  };
  if (!j.is_object() || !j.contains("intrinsic_matrix")) return bad("no intrinsic_matrix");
  const auto& m = j["intrinsic_matrix"];
  if (!m.is_array() || m.size() != 9) return bad("intrinsic_matrix is not 9 numbers");
  for (const auto& v : m)
    if (!v.is_number()) return bad("intrinsic_matrix holds a value that is not a number");
  PinholeIntrinsics k;
  if (j.contains("width") && j["width"].is_number_integer() && j.contains("height") &&
      j["height"].is_number_integer()) {
    const auto w = j["width"].get<std::int64_t>(), h = j["height"].get<std::int64_t>();
    if (w <= 0 || h <= 0 || w > 65535 || h > 65535) return bad("width/height not in 1..65535");
    k.width = static_cast<int>(w);
    k.height = static_cast<int>(h);
  }
  k.fx = m[0].get<double>();
  k.fy = m[4].get<double>();
  k.cx = m[6].get<double>();
  k.cy = m[7].get<double>();
  return k;
}

}  // namespace

Expected<OpenedSource> OpenRedwoodFolder(const fs::path& dir, const SourceOptions& opt) {
  SourceMeta meta;
  std::string color_dir;
  for (const char* c : {"color", "image", "rgb"}) {
    if (IsDir(dir / c)) {
      color_dir = c;
      break;
    }
  }
  std::vector<std::pair<std::string, std::string>> pairs;  // depth, colour (relative)
  if (IsFile(dir / "rgbd.match")) {
    TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(dir / "rgbd.match", 1 << 26));
    const auto lines = SplitLines(text);
    for (std::size_t i = 0; i < lines.size(); ++i) {
      const auto tok = SplitWhitespace(Trim(lines[i]));
      if (tok.empty()) continue;
      if (tok.size() != 2) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}:{}: expected 'depth colour'",
                                                          (dir / "rgbd.match").string(), i + 1));
      }
      pairs.emplace_back(tok[0], tok[1]);
    }
  } else {
    TELEMESH_ASSIGN_OR_RETURN(auto dn, ListNames(dir / "depth"));
    std::erase_if(dn, [](const std::string& n) { return !IsImageName(n); });
    std::vector<std::string> cn;
    if (!color_dir.empty()) {
      TELEMESH_ASSIGN_OR_RETURN(cn, ListNames(dir / color_dir));
      std::erase_if(cn, [](const std::string& n) { return !IsImageName(n); });
      if (cn.size() != dn.size()) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("{}: {} colour images in {}/ but {} depth images in depth/",
                                     dir.string(), cn.size(), color_dir, dn.size()));
      }
    }
    for (std::size_t i = 0; i < dn.size(); ++i)
      pairs.emplace_back("depth/" + dn[i], cn.empty() ? "" : color_dir + "/" + cn[i]);
  }
  std::vector<FrameFiles> frames;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    FrameFiles f;
    f.depth = dir / pairs[i].first;
    if (!pairs[i].second.empty()) f.color = dir / pairs[i].second;
    if (!IsFile(f.depth)) return Unexpected(Missing(f.depth, fmt::format("frame {}", i)));
    if (!f.color.empty() && !IsFile(f.color))
      return Unexpected(Missing(f.color, fmt::format("frame {}", i)));
    f.t_ns = NominalTime(i);
    frames.push_back(std::move(f));
  }
  if (IsFile(dir / "trajectory.log")) {
    TELEMESH_ASSIGN_OR_RETURN(auto log, ReadRedwoodLog(dir / "trajectory.log"));
    if (log.size() != frames.size()) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: {} poses for {} frames", (dir / "trajectory.log").string(),
                                   log.size(), frames.size()));
    }
    for (std::size_t i = 0; i < frames.size(); ++i) frames[i].T_world_cam = log[i].T;
    meta.notes.push_back("trajectory.log: camera-to-world, one entry per frame in order");
  }
  // The camera JSON: in the folder, else beside it (Open3D's test data keeps it one level up).
  PinholeIntrinsics k{0, 0, 525.0, 525.0, 319.5, 239.5};
  bool found = false;
  for (const fs::path& base : {dir, dir.parent_path()}) {
    for (const char* name :
         {"camera_intrinsic.json", "intrinsic.json", "camera_primesense.json", "camera.json"}) {
      if (IsFile(base / name)) {
        TELEMESH_ASSIGN_OR_RETURN(k, ReadOpen3dIntrinsics(base / name));
        meta.notes.push_back(fmt::format("intrinsics from {}", (base / name).string()));
        found = true;
        break;
      }
    }
    if (found) break;
  }
  if (!found)
    meta.notes.push_back("no camera JSON: Open3D's PrimeSense default 525, 525, 319.5, 239.5");
  meta.timestamps_synthesized = true;
  meta.nominal_rate_hz = kNominalHz;
  if (frames.empty())
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no frames found", dir.string()));
  TELEMESH_ASSIGN_OR_RETURN(Rig rig, MakeRig(frames.front(), k, opt, 1000.0f, meta));
  return Finish("redwood", dir, std::move(frames), std::move(rig), std::move(meta), MaskKind::kPng,
                opt);
}

// ------------------------------------------------------------------------------------------------
// ICL (pose.txt)

Expected<OpenedSource> OpenIclPoseFolder(const fs::path& dir, const SourceOptions& opt) {
  SourceMeta meta;
  auto numbered = [](const fs::path& d) -> Expected<std::vector<std::string>> {
    TELEMESH_ASSIGN_OR_RETURN(auto n, ListNames(d));
    std::erase_if(n, [](const std::string& s) { return !IsImageName(s); });
    // Numeric order (1.png, 2.png, ..., 10.png), names that are not numbers last in text order.
    std::stable_sort(n.begin(), n.end(), [](const std::string& a, const std::string& b) {
      std::int64_t x = 0, y = 0;
      const bool ax = ParseNumber(fs::path(a).stem().string(), x),
                 by = ParseNumber(fs::path(b).stem().string(), y);
      if (ax && by) return x < y;
      return ax && !by;
    });
    return n;
  };
  TELEMESH_ASSIGN_OR_RETURN(auto dn, numbered(dir / "depth"));
  TELEMESH_ASSIGN_OR_RETURN(auto cn, numbered(dir / "color"));
  if (cn.size() != dn.size()) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {} colour images but {} depth images",
                                                      dir.string(), cn.size(), dn.size()));
  }
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(dir / "pose.txt", 1 << 26));
  // pose.txt has no timestamps: "tx ty tz qx qy qz qw" per line. Parse it as a TUM trajectory with
  // line times.
  std::string tum;
  std::size_t n = 0;
  for (std::string_view line : SplitLines(text)) {
    if (Trim(line).empty()) continue;
    tum += fmt::format("{} {}\n", n++, line);
  }
  TELEMESH_ASSIGN_OR_RETURN(auto poses, ParseTumTrajectory(tum, (dir / "pose.txt").string()));
  if (poses.size() != dn.size()) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: {} poses for {} frames", (dir / "pose.txt").string(),
                                 poses.size(), dn.size()));
  }
  std::vector<FrameFiles> frames;
  for (std::size_t i = 0; i < dn.size(); ++i) {
    FrameFiles f;
    f.depth = dir / "depth" / dn[i];
    f.color = dir / "color" / cn[i];
    f.t_ns = NominalTime(i);
    f.T_world_cam = poses[i].T_world_cam;
    frames.push_back(std::move(f));
  }
  PinholeIntrinsics k = opt.intrinsics.value_or(IclDefault());
  meta.notes.push_back("pose.txt: camera-to-world, tx ty tz qx qy qz qw per frame");
  if (!opt.intrinsics)
    meta.notes.push_back("ICL-NUIM intrinsics 481.2, -480, 319.5, 239.5 (the folder has none)");
  ApplyIclFlip(frames, k, meta);
  meta.timestamps_synthesized = true;
  meta.nominal_rate_hz = kNominalHz;
  SourceOptions o2 = opt;
  o2.intrinsics.reset();
  TELEMESH_ASSIGN_OR_RETURN(Rig rig, MakeRig(frames.front(), k, o2, 5000.0f, meta));
  return Finish("icl-nuim", dir, std::move(frames), std::move(rig), std::move(meta), MaskKind::kPng,
                opt);
}

// ------------------------------------------------------------------------------------------------
// PCL image grabber

namespace {

std::string LowerExt(const std::string& name) {
  std::string e = fs::path(name).extension().string();
  std::transform(e.begin(), e.end(), e.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

// The <stamp> of "frame_<stamp>_<role>.<ext>", or nullopt when the name is not of that form.
std::optional<std::string> PclStamp(const std::string& name, std::string_view role, bool depth) {
  const std::string e = LowerExt(name);
  const bool ok_ext = depth ? (e == ".tiff" || e == ".tif" || e == ".png" || e == ".pgm")
                            : (e == ".tiff" || e == ".tif" || e == ".png" || e == ".jpg" ||
                               e == ".jpeg" || e == ".ppm");
  if (!ok_ext || !name.starts_with("frame_")) return std::nullopt;
  const std::string_view stem = std::string_view(name).substr(0, name.size() - e.size());
  const std::string suffix = fmt::format("_{}", role);
  if (!stem.ends_with(suffix) || stem.size() <= 6 + suffix.size()) return std::nullopt;
  return std::string(stem.substr(6, stem.size() - 6 - suffix.size()));
}

// Boost's ISO form "YYYYMMDDTHHMMSS[.fffffffff]" (what PCL's recorders put in the names) as ns
// since 1970, taken as UTC.
std::optional<std::int64_t> ParseIsoStamp(std::string_view s) {
  if (s.size() < 15 || s[8] != 'T') return std::nullopt;
  auto num = [&](std::size_t at, std::size_t n, int& v) {
    v = 0;
    for (std::size_t i = at; i < at + n; ++i) {
      if (s[i] < '0' || s[i] > '9') return false;
      v = v * 10 + (s[i] - '0');
    }
    return true;
  };
  int Y, M, D, h, m, sec;
  if (!num(0, 4, Y) || !num(4, 2, M) || !num(6, 2, D) || !num(9, 2, h) || !num(11, 2, m) ||
      !num(13, 2, sec))
    return std::nullopt;
  const std::chrono::year_month_day ymd{std::chrono::year{Y}, std::chrono::month{unsigned(M)},
                                        std::chrono::day{unsigned(D)}};
  if (!ymd.ok() || h > 23 || m > 59 || sec > 60) return std::nullopt;
  std::int64_t frac_ns = 0;
  if (s.size() > 15) {
    const std::size_t digits = s.size() - 16;
    if (s[15] != '.' || digits < 1 || digits > 9) return std::nullopt;
    int f = 0;
    if (!num(16, digits, f)) return std::nullopt;
    frac_ns = f;
    for (std::size_t i = digits; i < 9; ++i) frac_ns *= 10;
  }
  const std::int64_t days = std::chrono::sys_days(ymd).time_since_epoch().count();
  return ((days * 24 + h) * 60 + m) * 60 * 1'000'000'000LL + sec * 1'000'000'000LL + frac_ns;
}

}  // namespace

Expected<OpenedSource> OpenPclImageGrabberFolder(const fs::path& dir, const SourceOptions& opt) {
  SourceMeta meta;
  TELEMESH_ASSIGN_OR_RETURN(auto names, ListNames(dir));
  struct Named {
    std::string stamp, file;
  };
  std::vector<Named> depth, rgb;
  for (const std::string& n : names) {
    if (auto s = PclStamp(n, "depth", true)) {
      depth.push_back({*s, n});
    } else if (auto c = PclStamp(n, "rgb", false)) {
      rgb.push_back({*c, n});
    }
  }
  if (depth.empty()) {
    return MakeError(
        ErrorCode::kNotFound,
        fmt::format("{}: no frame_<timestamp>_depth.tiff (.tif, .png, .pgm) files", dir.string()));
  }
  std::map<std::string, std::string> rgb_by_stamp;
  for (const Named& c : rgb) {
    auto [it, fresh] = rgb_by_stamp.emplace(c.stamp, c.file);
    if (!fresh) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: {} and {} are both the colour of frame {}", dir.string(),
                                   it->second, c.file, c.stamp));
    }
  }
  std::map<std::string, std::string> depth_by_stamp;
  for (const Named& d : depth) {
    auto [it, fresh] = depth_by_stamp.emplace(d.stamp, d.file);
    if (!fresh) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: {} and {} are both the depth of frame {}", dir.string(),
                                   it->second, d.file, d.stamp));
    }
  }
  // Colour pairs with the depth of the same timestamp; failing that, when the counts agree, in
  // name order (PCL's ImageGrabber pairs the sorted lists by position).
  const bool by_stamp = std::all_of(depth.begin(), depth.end(),
                                    [&](const Named& d) { return rgb_by_stamp.count(d.stamp); });
  if (!rgb.empty() && !by_stamp) {
    if (rgb.size() != depth.size()) {
      const auto lone = std::find_if(depth.begin(), depth.end(),
                                     [&](const Named& d) { return !rgb_by_stamp.count(d.stamp); });
      return MakeError(
          ErrorCode::kNotFound,
          fmt::format("{}: {} has no frame_{}_rgb image, and the {} rgb images "
                      "cannot pair with the {} depth images in order",
                      dir.string(), lone->file, lone->stamp, rgb.size(), depth.size()));
    }
    meta.notes.push_back("rgb and depth names differ in timestamp: paired in name order");
  } else if (rgb.size() > depth.size()) {
    meta.notes.push_back(
        fmt::format("{} rgb image(s) without a depth image of the same timestamp "
                    "are not used",
                    rgb.size() - depth.size()));
  }
  std::vector<FrameFiles> frames;
  std::size_t stamped = 0;
  for (std::size_t i = 0; i < depth.size(); ++i) {
    FrameFiles f;
    f.depth = dir / depth[i].file;
    if (!rgb.empty()) f.color = dir / (by_stamp ? rgb_by_stamp[depth[i].stamp] : rgb[i].file);
    if (auto t = ParseIsoStamp(depth[i].stamp)) {
      f.t_ns = *t;
      ++stamped;
    }
    frames.push_back(std::move(f));
  }
  if (stamped == 0) {
    for (std::size_t i = 0; i < frames.size(); ++i) frames[i].t_ns = NominalTime(i);
    meta.timestamps_synthesized = true;
    meta.nominal_rate_hz = kNominalHz;
  } else if (stamped != frames.size()) {
    for (const Named& d : depth) {
      if (!ParseIsoStamp(d.stamp)) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("{}: '{}' is not a timestamp (YYYYMMDDTHHMMSS.ffffff), but "
                                     "other frames have one",
                                     (dir / d.file).string(), d.stamp));
      }
    }
  } else {
    // Names sort by time except where fractions differ in length ("05" after "05.5"): sort by time.
    std::stable_sort(frames.begin(), frames.end(),
                     [](const FrameFiles& a, const FrameFiles& b) { return a.t_ns < b.t_ns; });
    meta.notes.push_back(
        "frame_<YYYYMMDDTHHMMSS.ffffff>: times read as UTC (the recorder writes local time), so "
        "only their differences are meaningful");
  }
  // PCL's ImageGrabber defaults: focal length 525 at 640 pixels across, scaled with the width;
  // principal point at (width / 2, height / 2) in integers.
  TELEMESH_ASSIGN_OR_RETURN(auto dsize, DepthSize(frames.front().depth));
  PinholeIntrinsics k;
  k.width = dsize.first;
  k.height = dsize.second;
  k.fx = k.fy = 525.0 * dsize.first / 640.0;
  k.cx = static_cast<double>(dsize.first / 2);
  k.cy = static_cast<double>(dsize.second / 2);
  if (!opt.intrinsics) {
    meta.notes.push_back(
        fmt::format("PCL ImageGrabber default intrinsics {}, {}, {}, {} (525 at 640 px wide)", k.fx,
                    k.fy, k.cx, k.cy));
  }
  meta.notes.push_back("depth in millimetres (PCL's default depth units, 0.001 m)");
  TELEMESH_ASSIGN_OR_RETURN(Rig rig, MakeRig(frames.front(), k, opt, 1000.0f, meta));
  return Finish("pcl-image-grabber", dir, std::move(frames), std::move(rig), std::move(meta),
                MaskKind::kPng, opt);
}

// ------------------------------------------------------------------------------------------------
// OpenCV XML

namespace {

// The numbers of one `<name type_id="opencv-matrix">` element: rows x cols values.
Expected<std::vector<double>> XmlMatrix(std::string_view text, std::string_view name,
                                        std::string_view source, bool required, bool& found) {
  found = false;
  const std::string open = fmt::format("<{}", name);
  std::size_t at = 0;
  while (true) {
    at = text.find(open, at);
    if (at == std::string_view::npos) {
      if (!required) return std::vector<double>{};
      return MakeError(ErrorCode::kNotFound, fmt::format("{}: no <{}> matrix", source, name));
    }
    const char next = at + open.size() < text.size() ? text[at + open.size()] : '\0';
    if (next == '>' || next == ' ' || next == '\t' || next == '\n') break;
    at += open.size();
  }
  const std::string close = fmt::format("</{}>", name);
  const std::size_t end = text.find(close, at);
  if (end == std::string_view::npos) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: <{}> is not closed (truncated?)", source, name));
  }
  const std::string_view body = text.substr(at, end - at);
  auto tag = [&](std::string_view t) -> std::optional<std::string_view> {
    const std::string o = fmt::format("<{}>", t), c = fmt::format("</{}>", t);
    const std::size_t a = body.find(o);
    if (a == std::string_view::npos) return std::nullopt;
    const std::size_t b = body.find(c, a);
    if (b == std::string_view::npos) return std::nullopt;
    return Trim(body.substr(a + o.size(), b - a - o.size()));
  };
  const auto rows_s = tag("rows"), cols_s = tag("cols"), data_s = tag("data");
  int rows = 0, cols = 0;
  if (!rows_s || !cols_s || !data_s || !ParseNumber(*rows_s, rows) || !ParseNumber(*cols_s, cols) ||
      rows <= 0 || cols <= 0 || rows > 16 || cols > 16) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: <{}> lacks valid rows, cols and data", source, name));
  }
  std::vector<double> v;
  for (std::string_view u : SplitWhitespace(*data_s)) {
    double d;
    if (!ParseNumber(u, d) || !std::isfinite(d)) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: <{}> value '{}' is not a number", source, name, u));
    }
    v.push_back(d);
  }
  if (v.size() != static_cast<std::size_t>(rows * cols)) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: <{}> has {} values for {} x {}", source,
                                                      name, v.size(), rows, cols));
  }
  found = true;
  return v;
}

}  // namespace

Expected<OpenCvXmlCamera> ParseOpenCvCameraXml(std::string_view text, std::string_view source) {
  if (text.find("<opencv_storage>") == std::string_view::npos) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: not an OpenCV XML file (no <opencv_storage>)", source));
  }
  if (text.find("</opencv_storage>") == std::string_view::npos) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: <opencv_storage> is not closed (truncated)", source));
  }
  OpenCvXmlCamera cam;
  bool found = false;
  TELEMESH_ASSIGN_OR_RETURN(auto K, XmlMatrix(text, "intrinsic", source, true, found));
  if (K.size() != 9)
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: <intrinsic> is not 3 x 3", source));
  cam.fx = K[0];
  cam.fy = K[4];
  cam.cx = K[2];
  cam.cy = K[5];
  for (const char* dn : {"distortion", "dist_coeffs", "D"}) {
    TELEMESH_ASSIGN_OR_RETURN(auto d, XmlMatrix(text, dn, source, false, found));
    if (!found) continue;
    if (d.size() > 8)
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: <{}> has {} values (at most 8)", source, dn, d.size()));
    double* dst[8] = {&cam.distortion.k1, &cam.distortion.k2, &cam.distortion.p1,
                      &cam.distortion.p2, &cam.distortion.k3, &cam.distortion.k4,
                      &cam.distortion.k5, &cam.distortion.k6};
    for (std::size_t i = 0; i < d.size(); ++i) *dst[i] = d[i];
    break;
  }
  bool has_r = false, has_t = false;
  TELEMESH_ASSIGN_OR_RETURN(auto R, XmlMatrix(text, "R", source, false, has_r));
  TELEMESH_ASSIGN_OR_RETURN(auto t, XmlMatrix(text, "t", source, false, has_t));
  if (has_r != has_t)
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: has only one of <R> and <t>", source));
  if (has_r) {
    if (R.size() != 9 || t.size() != 3)
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: <R> must be 3 x 3 and <t> 3 x 1", source));
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int k = 0; k < 9; ++k) m(k / 3, k % 3) = R[static_cast<std::size_t>(k)];
    for (int k = 0; k < 3; ++k) m(k, 3) = t[static_cast<std::size_t>(k)];
    // The file stores floats (dt f): allow their rounding in the orthonormality check.
    auto T = Transform3d::FromMatrixChecked(m, 1e-3);
    if (!T) return Unexpected(T.error().WithContext(std::string(source) + ": <R>"));
    cam.T_world_cam = *T;
    cam.has_pose = true;
  }
  return cam;
}

Expected<OpenedSource> OpenOpenCvXmlFolder(const fs::path& dir, const SourceOptions& opt) {
  SourceMeta meta;
  TELEMESH_ASSIGN_OR_RETURN(auto names, ListNames(dir));
  const std::set<std::string> have(names.begin(), names.end());
  std::vector<FrameFiles> frames;
  std::optional<OpenCvXmlCamera> first_cam;
  bool jpeg_masks = false;
  std::string prev_stem;
  for (const std::string& n : names) {
    if (!n.ends_with("_camera.xml")) continue;
    const std::string stem = n.substr(0, n.size() - std::string_view("_camera.xml").size());
    const fs::path xml = dir / n;
    TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(xml, 1 << 20));
    TELEMESH_ASSIGN_OR_RETURN(OpenCvXmlCamera cam, ParseOpenCvCameraXml(text, xml.string()));
    if (!first_cam) {
      first_cam = cam;
    } else if (cam.fx != first_cam->fx || cam.fy != first_cam->fy || cam.cx != first_cam->cx ||
               cam.cy != first_cam->cy) {
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("{}: intrinsics differ from the first frame's ({} {} {} {} vs "
                                   "{} {} {} {}); one camera per folder is supported",
                                   xml.string(), cam.fx, cam.fy, cam.cx, cam.cy, first_cam->fx,
                                   first_cam->fy, first_cam->cx, first_cam->cy));
    }
    // Frame numbers must run without gaps (a missing frame is an error, not a silent skip).
    std::int64_t a = 0, b = 0;
    if (!prev_stem.empty() && ParseNumber(prev_stem, a) && ParseNumber(stem, b) && b != a + 1) {
      return MakeError(ErrorCode::kNotFound,
                       fmt::format("{}: frame {} is missing (frames {} and {} exist)", dir.string(),
                                   a + 1, prev_stem, stem));
    }
    prev_stem = stem;
    FrameFiles f;
    f.depth = dir / (stem + "_depth.png");
    if (!have.count(stem + "_depth.png"))
      return Unexpected(Missing(f.depth, fmt::format("{} exists", n)));
    for (const char* ext : {".jpg", ".png"}) {
      if (have.count(stem + ext)) {
        f.color = dir / (stem + ext);
        break;
      }
    }
    if (have.count(stem + "_mask.jpg")) {
      f.mask = dir / (stem + "_mask.jpg");
      jpeg_masks = true;
    } else if (have.count(stem + "_mask.png")) {
      f.mask = dir / (stem + "_mask.png");
    }
    if (cam.has_pose) f.T_world_cam = cam.T_world_cam;
    f.t_ns = NominalTime(frames.size());
    frames.push_back(std::move(f));
  }
  if (!first_cam)
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no *_camera.xml files", dir.string()));
  const bool mixed = std::any_of(frames.begin(), frames.end(), [](const FrameFiles& f) {
    return !f.mask.empty() && f.mask.extension() == ".png";
  });
  if (jpeg_masks && mixed) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("{}: mixes JPEG and PNG masks", dir.string()));
  }
  PinholeIntrinsics k{0, 0, first_cam->fx, first_cam->fy, first_cam->cx, first_cam->cy};
  meta.timestamps_synthesized = true;
  meta.nominal_rate_hz = kNominalHz;
  meta.notes.push_back("_camera.xml: R, t with p_world = R p_cam + t (camera-to-world)");
  if (jpeg_masks) meta.notes.push_back("JPEG masks thresholded at 128");
  TELEMESH_ASSIGN_OR_RETURN(Rig rig, MakeRig(frames.front(), k, opt, 1000.0f, meta));
  rig.sensors[0].depth_camera.distortion = first_cam->distortion;
  rig.sensors[0].color_camera.distortion = first_cam->distortion;
  return Finish("opencv-xml", dir, std::move(frames), std::move(rig), std::move(meta),
                jpeg_masks ? MaskKind::kJpegThreshold : MaskKind::kPng, opt);
}

// ------------------------------------------------------------------------------------------------
// organized PCD

Expected<IntrinsicsFit> FitOrganizedIntrinsics(const std::vector<Eigen::Vector3f>& positions,
                                               int width, int height) {
  if (width <= 0 || height <= 1 ||
      positions.size() != static_cast<std::size_t>(width) * static_cast<std::size_t>(height)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{} points are not an organized {} x {} grid", positions.size(),
                                 width, height));
  }
  // Two independent 1-D least-squares lines: u = fx a + cx with a = x/z, and v = fy b + cy with b =
  // y/z.
  double su = 0, sa = 0, saa = 0, sau = 0, sv = 0, sb = 0, sbb = 0, sbv = 0;
  std::size_t n = 0;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3f& p =
          positions[static_cast<std::size_t>(v) * static_cast<std::size_t>(width) +
                    static_cast<std::size_t>(u)];
      if (!p.allFinite() || p.z() <= 0) continue;
      const double a = p.x() / p.z(), b = p.y() / p.z();
      su += u;
      sa += a;
      saa += a * a;
      sau += a * u;
      sv += v;
      sb += b;
      sbb += b * b;
      sbv += b * v;
      ++n;
    }
  }
  if (n < 16)
    return MakeError(
        ErrorCode::kCorrupt,
        fmt::format("only {} points in front of the camera: cannot estimate intrinsics", n));
  const double N = static_cast<double>(n);
  const double da = N * saa - sa * sa, db = N * sbb - sb * sb;
  if (!(da > 0) || !(db > 0))
    return MakeError(ErrorCode::kCorrupt, "points are degenerate: cannot estimate intrinsics");
  IntrinsicsFit fit;
  PinholeIntrinsics& k = fit.intrinsics;
  k.width = width;
  k.height = height;
  k.fx = (N * sau - sa * su) / da;
  k.cx = (su - k.fx * sa) / N;
  k.fy = (N * sbv - sb * sv) / db;
  k.cy = (sv - k.fy * sb) / N;
  double e2 = 0;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3f& p =
          positions[static_cast<std::size_t>(v) * static_cast<std::size_t>(width) +
                    static_cast<std::size_t>(u)];
      if (!p.allFinite() || p.z() <= 0) continue;
      const double du = k.fx * p.x() / p.z() + k.cx - u, dv = k.fy * p.y() / p.z() + k.cy - v;
      e2 += du * du + dv * dv;
    }
  }
  fit.rms_px = std::sqrt(e2 / N);
  fit.points = n;
  return fit;
}

namespace {

// A one-frame source holding the frame decoded from an organized cloud.
class SingleFrameSource final : public IndexedSource {
 public:
  SingleFrameSource(std::string describe, Rig rig, FrameSet set)
      : describe_(std::move(describe)), rig_(std::move(rig)), set_(std::move(set)) {}
  const Rig& rig() const override { return rig_; }
  std::int64_t size() const override { return 1; }
  std::string Describe() const override { return describe_; }
  Expected<bool> Next(FrameSet& out) override {
    if (done_) return false;
    out = set_;
    done_ = true;
    return true;
  }
  Status Read(std::size_t i, FrameSet& out) const override {
    if (i != 0) return MakeError(ErrorCode::kOutOfRange, fmt::format("frame {} of 1", i));
    out = set_;
    return {};
  }

 private:
  std::string describe_;
  Rig rig_;
  FrameSet set_;
  bool done_ = false;
};

}  // namespace

Expected<OpenedSource> OpenOrganizedPcd(const fs::path& path, const SourceOptions& opt) {
  TELEMESH_ASSIGN_OR_RETURN(PcdCloud pcd, ReadPcd(path));
  if (!pcd.organized()) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("{}: an unorganized cloud ({} x 1) is not an RGB-D frame",
                                 path.string(), pcd.width));
  }
  SourceMeta meta;
  std::vector<Eigen::Vector3f> pos = pcd.cloud.positions;
  // Some clouds (PCL's correspondence-grouping scenes) look down -z: turn them 180 degrees about x,
  // a proper rotation, so the camera looks down +z; T_rig_depth records the turn.
  std::size_t neg = 0, pos_z = 0;
  for (const auto& p : pos) {
    if (!p.allFinite()) continue;
    (p.z() < 0 ? neg : pos_z)++;
  }
  Transform3d T_rig_depth;
  if (neg > pos_z) {
    const Eigen::Matrix3d Rx = Eigen::Vector3d(1, -1, -1).asDiagonal();
    T_rig_depth = Transform3d::FromRt(Rx, Eigen::Vector3d::Zero());
    for (auto& p : pos) p = Eigen::Vector3f(p.x(), -p.y(), -p.z());
    meta.notes.push_back(
        "points have z < 0: the depth camera is the cloud frame turned 180 degrees about x");
  }
  TELEMESH_ASSIGN_OR_RETURN(IntrinsicsFit fit, FitOrganizedIntrinsics(pos, pcd.width, pcd.height));
  if (fit.intrinsics.fx <= 0 || fit.intrinsics.fy <= 0) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: estimated focal lengths {:.1f}, {:.1f} are not positive "
                                 "(the grid is mirrored)",
                                 path.string(), fit.intrinsics.fx, fit.intrinsics.fy));
  }
  meta.notes.push_back(
      fmt::format("intrinsics estimated from {} points, RMS {:.3f} px", fit.points, fit.rms_px));
  const float units = opt.depth_units_per_m.value_or(1000.0f);
  SensorCalibration s;
  s.name = "cam0";
  s.depth_camera.intrinsics = opt.intrinsics.value_or(fit.intrinsics);
  s.color_camera = s.depth_camera;
  s.depth_units_per_m = units;
  s.T_rig_depth = T_rig_depth;
  Rig rig;
  rig.sensors.push_back(s);
  TELEMESH_RETURN_IF_ERROR(rig.Validate());
  FrameSet set;
  set.frames.resize(1);
  RGBDFrame& f = set.frames[0];
  f.depth.units_per_m = units;
  f.depth.raw = Image<std::uint16_t>(pcd.width, pcd.height);
  const bool color = !pcd.cloud.colors.empty() && opt.load_color;
  if (color) f.color = ColorImage(pcd.width, pcd.height);
  for (std::size_t i = 0; i < pos.size(); ++i) {
    const Eigen::Vector3f& p = pos[i];
    const double raw = p.allFinite() && p.z() > 0 ? std::round(p.z() * units) : 0.0;
    f.depth.raw.data()[i] = static_cast<std::uint16_t>(std::clamp(raw, 0.0, 65535.0));
    if (color) f.color.data()[i] = pcd.cloud.colors[i];
  }
  meta.format = "pcd-organized";
  meta.frames = 1;
  meta.has_color = color;
  meta.notes.push_back(fmt::format("depth is z quantized to 1/{} m", units));
  OpenedSource out;
  out.meta = std::move(meta);
  out.source = std::make_unique<SingleFrameSource>(fmt::format("organized PCD {}", path.string()),
                                                   std::move(rig), std::move(set));
  return out;
}

}  // namespace telemesh::io
