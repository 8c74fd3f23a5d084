#include "telemesh/io/rig_folder.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <sstream>

#include <fmt/format.h>

#include "telemesh/io/depth_zstd.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/io/trajectory.hpp"

namespace telemesh::io {
namespace fs = std::filesystem;
namespace {

constexpr const char* kIndexHeader = "frame,sensor,t_capture_ns,depth,color,mask";

std::string ImagePath(const std::string& sensor, const char* kind, std::int64_t index,
                      const std::string& ext) {
  return fmt::format("{}/{}/{:06d}{}", sensor, kind, index, ext);
}

// Splits one CSV line of plain fields (no quoting: paths in a rig folder never hold commas).
std::vector<std::string_view> SplitCsv(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    out.push_back(line.substr(
        start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

template <typename T>
bool ParseInt(std::string_view s, T& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool IsZstdDepth(std::string_view p) { return p.ends_with(".zst"); }

bool SafeRelativePath(std::string_view p) {
  if (p.empty() || p.front() == '/') return false;
  return p.find("..") == std::string_view::npos;
}

}  // namespace

// ----------------------------------------------------------------------------------------------
// imu.csv

std::string ImuCsvHead(const std::optional<Transform3d>& T_rig_imu) {
  std::string out;
  if (T_rig_imu) {
    const Eigen::Quaterniond q = T_rig_imu->Quaternion().normalized();
    out += fmt::format("# T_rig_imu {} {} {} {} {} {} {}\n", T_rig_imu->t.x(), T_rig_imu->t.y(),
                       T_rig_imu->t.z(), q.x(), q.y(), q.z(), q.w());
  }
  out += kImuCsvHeader;
  out += '\n';
  return out;
}

std::string FormatImuCsv(std::span<const ImuSample> samples) {
  std::string out;
  for (const ImuSample& m : samples) {
    out += fmt::format("{},{},{},{},{},{},{}\n", m.t_ns, m.accel.x(), m.accel.y(), m.accel.z(),
                       m.gyro.x(), m.gyro.y(), m.gyro.z());
  }
  return out;
}

Expected<ImuCsv> ReadImuCsv(const fs::path& file) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(file, 1u << 30));
  return ParseImuCsv(text, file.string());
}

Expected<ImuCsv> ParseImuCsv(std::string_view text, std::string_view name) {
  ImuCsv out;
  std::istringstream lines{std::string(text)};
  std::string line;
  std::size_t line_no = 0;
  bool header = false;
  const auto bad = [&](const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}:{}: {}", name, line_no, what));
  };
  const auto number = [](std::string_view f, double& v) {
    const auto r = std::from_chars(f.data(), f.data() + f.size(), v);
    return r.ec == std::errc() && r.ptr == f.data() + f.size() && std::isfinite(v);
  };
  while (std::getline(lines, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    if (line[0] == '#') {
      constexpr std::string_view kTag = "# T_rig_imu ";
      if (header || !std::string_view(line).starts_with(kTag)) continue;  // a comment
      std::istringstream in(line.substr(kTag.size()));
      double v[7];
      for (double& x : v) {
        std::string f;
        if (!(in >> f) || !number(f, x)) return bad("T_rig_imu: expected tx ty tz qx qy qz qw");
      }
      const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
      if (std::abs(q.norm() - 1.0) > 1e-6)
        return bad(fmt::format("T_rig_imu: quaternion norm {} is not 1", q.norm()));
      out.T_rig_imu =
          Transform3d::FromRt(q.normalized().toRotationMatrix(), Eigen::Vector3d(v[0], v[1], v[2]));
      continue;
    }
    if (!header) {
      if (line != kImuCsvHeader)
        return bad(fmt::format("header is '{}', expected '{}'", line, kImuCsvHeader));
      header = true;
      continue;
    }
    const auto f = SplitCsv(line);
    if (f.size() != 7) return bad(fmt::format("{} fields, expected 7", f.size()));
    ImuSample m;
    if (!ParseInt(f[0], m.t_ns)) return bad(fmt::format("t_ns '{}' is not an integer", f[0]));
    if (!out.samples.empty() && m.t_ns < out.samples.back().t_ns)
      return bad(fmt::format("t_ns {} goes back (previous {})", m.t_ns, out.samples.back().t_ns));
    constexpr const char* kNames[6] = {"ax", "ay", "az", "gx", "gy", "gz"};
    for (int k = 0; k < 6; ++k) {
      double v = 0;
      if (!number(f[static_cast<std::size_t>(k + 1)], v))
        return bad(fmt::format("{} '{}' is not a finite number", kNames[k],
                               f[static_cast<std::size_t>(k + 1)]));
      (k < 3 ? m.accel : m.gyro)[k % 3] = v;
    }
    out.samples.push_back(m);
  }
  if (!header) return MakeError(ErrorCode::kCorrupt, fmt::format("{}: no header", name));
  return out;
}

// ----------------------------------------------------------------------------------------------
// writer

Expected<RigFolderWriter> RigFolderWriter::Create(const fs::path& dir, const Rig& rig,
                                                  const RigFolderWriteOptions& options) {
  TELEMESH_RETURN_IF_ERROR(rig.Validate());
  if (options.color_extension != ".jpg" && options.color_extension != ".png") {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("colour extension '{}' is not .jpg or .png", options.color_extension));
  }
  if (options.depth_format != "png" && options.depth_format != "zstd") {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("depth format '{}' is not png or zstd", options.depth_format));
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot create folder: {}", dir.string(), ec.message()));
  TELEMESH_RETURN_IF_ERROR(WriteRigJson(dir / "rig.json", rig));
  RigFolderWriter w;
  w.dir_ = dir;
  w.rig_ = rig;
  w.options_ = options;
  const fs::path index = dir / "frames.csv";
  w.index_ = std::fopen(index.c_str(), "wb");
  if (!w.index_) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot create", index.string()));
  std::fprintf(w.index_, "%s\n", kIndexHeader);
  std::fflush(w.index_);
  return w;
}

RigFolderWriter::RigFolderWriter(RigFolderWriter&& o) noexcept
    : dir_(std::move(o.dir_)),
      rig_(std::move(o.rig_)),
      options_(std::move(o.options_)),
      index_(o.index_),
      gt_(o.gt_),
      imu_(o.imu_),
      image_bytes_(o.image_bytes_) {
  o.index_ = nullptr;
  o.gt_ = nullptr;
  o.imu_ = nullptr;
}

RigFolderWriter& RigFolderWriter::operator=(RigFolderWriter&& o) noexcept {
  if (this != &o) {
    (void)Close();
    dir_ = std::move(o.dir_);
    rig_ = std::move(o.rig_);
    options_ = std::move(o.options_);
    index_ = o.index_;
    gt_ = o.gt_;
    imu_ = o.imu_;
    image_bytes_ = o.image_bytes_;
    o.index_ = nullptr;
    o.gt_ = nullptr;
    o.imu_ = nullptr;
  }
  return *this;
}

RigFolderWriter::~RigFolderWriter() { (void)Close(); }

void RigFolderWriter::Count(const fs::path& file) {
  std::error_code ec;
  const std::uintmax_t n = fs::file_size(file, ec);
  if (!ec) image_bytes_ += n;
}

Status RigFolderWriter::Write(std::int64_t frame_index, const RGBDFrame& frame) {
  if (!index_)
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: writer is closed", dir_.string()));
  if (frame.sensor_id >= rig_.size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("frame {}: sensor {} is not in the rig of {} sensors", frame_index,
                                 frame.sensor_id, rig_.size()));
  }
  if (frame_index < 0)
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("frame index {} < 0", frame_index));
  const std::string& name = rig_.sensors[frame.sensor_id].name;
  std::string depth;
  if (options_.depth_format == "zstd") {
    depth = ImagePath(name, "depth", frame_index, ".depth.zst");
    DepthZstdOptions zo;
    zo.level = options_.zstd_level;
    TELEMESH_RETURN_IF_ERROR(WriteDepthZstd(dir_ / depth, frame.depth.raw.view(),
                                            rig_.sensors[frame.sensor_id].depth_units_per_m, zo));
  } else {
    depth = ImagePath(name, "depth", frame_index, ".png");
    TELEMESH_RETURN_IF_ERROR(
        WriteDepthPng(dir_ / depth, frame.depth.raw.view(), options_.png_level));
  }
  Count(dir_ / depth);
  std::string color, mask;
  if (!frame.color.empty()) {
    color = ImagePath(name, "color", frame_index, options_.color_extension);
    TELEMESH_RETURN_IF_ERROR(
        WriteColorImage(dir_ / color, frame.color.view(), options_.jpeg_quality));
    Count(dir_ / color);
  }
  if (!frame.mask.empty()) {
    mask = ImagePath(name, "mask", frame_index, ".png");
    TELEMESH_RETURN_IF_ERROR(WriteMaskPng(dir_ / mask, frame.mask.view(), options_.png_level));
    Count(dir_ / mask);
  }
  std::fprintf(index_, "%lld,%u,%lld,%s,%s,%s\n", static_cast<long long>(frame_index),
               frame.sensor_id, static_cast<long long>(frame.t_capture_ns), depth.c_str(),
               color.c_str(), mask.c_str());
  if (std::fflush(index_) != 0) {
    return MakeError(ErrorCode::kIo, fmt::format("{}: cannot append to frames.csv", dir_.string()));
  }
  return {};
}

Status RigFolderWriter::Write(const FrameSet& set) {
  for (const RGBDFrame& f : set.frames) TELEMESH_RETURN_IF_ERROR(Write(set.index, f));
  if (!set.imu.empty()) {
    std::string text = FormatImuCsv(set.imu);
    if (!imu_) {
      const fs::path path = dir_ / "imu.csv";
      imu_ = std::fopen(path.c_str(), "wb");
      if (!imu_) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot create", path.string()));
      text = ImuCsvHead(rig_.T_rig_imu) + text;
    }
    if (std::fputs(text.c_str(), imu_) < 0 || std::fflush(imu_) != 0) {
      return MakeError(ErrorCode::kIo, fmt::format("{}: cannot append to imu.csv", dir_.string()));
    }
  }
  if (!set.T_world_rig_gt || set.frames.empty()) return {};
  // The reader keys poses by the frame set's time, which is that of its lowest sensor id.
  const RGBDFrame* first = &set.frames.front();
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id < first->sensor_id) first = &f;
  }
  std::string text = FormatTumTrajectory({TimedPose{first->t_capture_ns, *set.T_world_rig_gt}});
  if (!gt_) {
    const fs::path path = dir_ / "groundtruth.txt";
    gt_ = std::fopen(path.c_str(), "wb");
    if (!gt_) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot create", path.string()));
  } else {
    text.erase(0, text.find('\n') + 1);  // the comment line once, at the top
  }
  if (std::fputs(text.c_str(), gt_) < 0 || std::fflush(gt_) != 0) {
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot append to groundtruth.txt", dir_.string()));
  }
  return {};
}

Status RigFolderWriter::Close() {
  bool ok = true;
  if (gt_) ok = std::fclose(gt_) == 0;
  gt_ = nullptr;
  if (imu_) ok = std::fclose(imu_) == 0 && ok;
  imu_ = nullptr;
  if (!index_) return {};
  ok = std::fclose(index_) == 0 && ok;
  index_ = nullptr;
  if (!ok)
    return MakeError(ErrorCode::kIo, fmt::format("{}: cannot close frames.csv", dir_.string()));
  return {};
}

// ----------------------------------------------------------------------------------------------
// reader

Expected<std::unique_ptr<RigFolderSource>> RigFolderSource::Open(const fs::path& dir) {
  auto src = std::make_unique<RigFolderSource>();
  src->dir_ = dir;
  TELEMESH_ASSIGN_OR_RETURN(src->rig_, ReadRigJson(dir / "rig.json"));
  const fs::path index_path = dir / "frames.csv";
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(index_path, 1u << 30));
  std::istringstream lines(text);
  std::string line;
  std::size_t line_no = 0;
  while (std::getline(lines, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    if (line_no == 1) {
      if (line != kIndexHeader) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}:1: header is '{}', expected '{}'",
                                                          index_path.string(), line, kIndexHeader));
      }
      continue;
    }
    const auto f = SplitCsv(line);
    auto bad = [&](const std::string& what) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}:{}: {}", index_path.string(), line_no, what));
    };
    if (f.size() != 6) return bad(fmt::format("{} fields, expected 6", f.size()));
    RigFolderEntry e;
    if (!ParseInt(f[0], e.frame_index) || e.frame_index < 0)
      return bad(fmt::format("frame '{}' is not an index", f[0]));
    if (!ParseInt(f[1], e.sensor_id) || e.sensor_id >= src->rig_.size()) {
      return bad(
          fmt::format("sensor '{}' is not one of the rig's {} sensors", f[1], src->rig_.size()));
    }
    if (!ParseInt(f[2], e.t_capture_ns))
      return bad(fmt::format("t_capture_ns '{}' is not an integer", f[2]));
    if (!SafeRelativePath(f[3]))
      return bad(fmt::format("depth path '{}' is not a path inside the folder", f[3]));
    for (int k : {4, 5}) {
      if (!f[static_cast<std::size_t>(k)].empty() &&
          !SafeRelativePath(f[static_cast<std::size_t>(k)])) {
        return bad(fmt::format("path '{}' is not a path inside the folder",
                               f[static_cast<std::size_t>(k)]));
      }
    }
    e.depth = std::string(f[3]);
    e.color = std::string(f[4]);
    e.mask = std::string(f[5]);
    src->entries_.push_back(std::move(e));
  }
  std::stable_sort(src->entries_.begin(), src->entries_.end(),
                   [](const RigFolderEntry& a, const RigFolderEntry& b) {
                     return a.frame_index != b.frame_index ? a.frame_index < b.frame_index
                                                           : a.sensor_id < b.sensor_id;
                   });
  for (std::size_t i = 0; i < src->entries_.size(); ++i) {
    const RigFolderEntry& e = src->entries_[i];
    if (i > 0 && src->entries_[i - 1].frame_index == e.frame_index) {
      if (src->entries_[i - 1].sensor_id == e.sensor_id) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("{}: frame {} of sensor {} is listed twice",
                                     index_path.string(), e.frame_index, e.sensor_id));
      }
      continue;
    }
    src->frame_starts_.push_back(i);
  }
  // Ground truth (optional): one pose per frame set, matched by the set's time exactly (the
  // writer's 9 decimals are nanoseconds).
  const fs::path gt_path = dir / "groundtruth.txt";
  src->gt_.assign(src->frame_starts_.size(), std::nullopt);
  if (IsFile(gt_path)) {
    TELEMESH_ASSIGN_OR_RETURN(std::vector<TimedPose> poses, ReadTumTrajectory(gt_path));
    for (std::size_t k = 0; k < src->frame_starts_.size(); ++k) {
      const std::int64_t t = src->entries_[src->frame_starts_[k]].t_capture_ns;
      auto it = std::lower_bound(poses.begin(), poses.end(), t,
                                 [](const TimedPose& p, std::int64_t v) { return p.t_ns < v; });
      if (it != poses.end() && it->t_ns == t) {
        src->gt_[k] = it->T_world_cam;
        ++src->gt_frames_;
      }
    }
  }
  // IMU (optional): frame set k gets the samples with times in (t(k - 1), t(k)]; set 0 every sample
  // up to its time. Samples after the last set belong to none.
  const fs::path imu_path = dir / "imu.csv";
  src->imu_starts_.assign(src->frame_starts_.size() + 1, 0);
  if (IsFile(imu_path)) {
    TELEMESH_ASSIGN_OR_RETURN(ImuCsv imu, ReadImuCsv(imu_path));
    if (imu.T_rig_imu) src->rig_.T_rig_imu = imu.T_rig_imu;
    src->imu_ = std::move(imu.samples);
    std::size_t j = 0;
    for (std::size_t k = 0; k < src->frame_starts_.size(); ++k) {
      src->imu_starts_[k] = j;
      const std::int64_t t = src->entries_[src->frame_starts_[k]].t_capture_ns;
      while (j < src->imu_.size() && src->imu_[j].t_ns <= t) ++j;
    }
    src->imu_starts_.back() = j;
  }
  return src;
}

Status RigFolderSource::Read(std::size_t i, FrameSet& out) const {
  if (i >= frame_starts_.size()) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("frame set {} of {}", i, frame_starts_.size()));
  }
  const std::size_t begin = frame_starts_[i];
  const std::size_t end = i + 1 < frame_starts_.size() ? frame_starts_[i + 1] : entries_.size();
  out.frames.resize(end - begin);
  out.index = entries_[begin].frame_index;
  out.t_ns = entries_[begin].t_capture_ns;
  out.T_world_rig_gt = gt_[i];
  out.imu.assign(imu_.begin() + static_cast<std::ptrdiff_t>(imu_starts_[i]),
                 imu_.begin() + static_cast<std::ptrdiff_t>(imu_starts_[i + 1]));
  for (std::size_t k = begin; k < end; ++k) {
    const RigFolderEntry& e = entries_[k];
    RGBDFrame& f = out.frames[k - begin];
    const SensorCalibration& cal = rig_.sensors[e.sensor_id];
    f.sensor_id = e.sensor_id;
    f.t_capture_ns = e.t_capture_ns;
    if (IsZstdDepth(e.depth)) {
      DepthZstdHeader hd;
      TELEMESH_ASSIGN_OR_RETURN(f.depth.raw, ReadDepthZstd(dir_ / e.depth, &hd));
      if (hd.units_per_m != cal.depth_units_per_m) {
        return MakeError(
            ErrorCode::kCorrupt,
            fmt::format("{}: depth scale {} units/m but rig.json says {} for sensor {}",
                        (dir_ / e.depth).string(), hd.units_per_m, cal.depth_units_per_m,
                        cal.name));
      }
    } else {
      TELEMESH_ASSIGN_OR_RETURN(f.depth.raw, ReadDepthPng(dir_ / e.depth));
    }
    f.depth.units_per_m = cal.depth_units_per_m;
    const PinholeIntrinsics& dk = cal.depth_camera.intrinsics;
    if (f.depth.width() != dk.width || f.depth.height() != dk.height) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: depth is {} x {} but rig.json says {} x {} for sensor {}",
                                   (dir_ / e.depth).string(), f.depth.width(), f.depth.height(),
                                   dk.width, dk.height, cal.name));
    }
    f.color = ColorImage();
    if (!e.color.empty()) {
      TELEMESH_ASSIGN_OR_RETURN(f.color, ReadColorImage(dir_ / e.color));
      const PinholeIntrinsics& ck = cal.color_camera.intrinsics;
      if (f.color.width() != ck.width || f.color.height() != ck.height) {
        return MakeError(
            ErrorCode::kCorrupt,
            fmt::format("{}: colour is {} x {} but rig.json says {} x {} for sensor {}",
                        (dir_ / e.color).string(), f.color.width(), f.color.height(), ck.width,
                        ck.height, cal.name));
      }
    }
    f.mask = MaskImage();
    if (!e.mask.empty()) {
      TELEMESH_ASSIGN_OR_RETURN(f.mask, ReadMaskPng(dir_ / e.mask));
      if (f.mask.width() != dk.width || f.mask.height() != dk.height) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}: mask is {} x {}, depth is {} x {}",
                                                          (dir_ / e.mask).string(), f.mask.width(),
                                                          f.mask.height(), dk.width, dk.height));
      }
    }
  }
  return {};
}

Expected<bool> RigFolderSource::Next(FrameSet& out) {
  if (next_ >= frame_starts_.size()) return false;
  // Advance first: a frame that fails to read is reported once, and the next call moves on
  // (--skip-bad).
  const std::size_t i = next_++;
  TELEMESH_RETURN_IF_ERROR(Read(i, out));
  return true;
}

std::string RigFolderSource::Describe() const {
  return fmt::format("rig folder {}, {} sensor(s), {} frame set(s)", dir_.string(), rig_.size(),
                     size());
}

}  // namespace telemesh::io
