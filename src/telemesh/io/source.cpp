#include "telemesh/io/source.hpp"
#include "telemesh/io/file.hpp"

#include <algorithm>

#include <fmt/format.h>

#include "telemesh/io/azure_kinect.hpp"
#include "telemesh/io/datasets.hpp"
#include "telemesh/io/lidar.hpp"
#include "telemesh/io/openni2.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/rig_folder.hpp"

namespace telemesh::io {
namespace fs = std::filesystem;
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

struct Detected {
  std::string format;
  fs::path path;
};

// Detection looks only at names (never decodes), so it is cheap and the same for info and open.
Expected<Detected> Detect(const fs::path& path, int depth) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("{}: no such file or folder", path.string()));
  if (IsFile(path)) {
    const std::string name = Lower(path.filename().string());
    if (name.ends_with(".pcd")) return Detected{"pcd-organized", path};
    if (name.ends_with(".mkv")) return Detected{"azure-kinect-mkv", path};
    if (name.ends_with(".oni")) return Detected{"openni2", path};
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("{}: not an RGB-D source (no known format for this file)", path.string()));
  }
  if (IsFile(path / "rig.json") && IsFile(path / "frames.csv")) return Detected{"rig-folder", path};
  if (IsFile(path / "rgb.txt") && IsFile(path / "depth.txt")) return Detected{"tum", path};
  if (IsFile(path / "associations.txt")) return Detected{"icl-nuim", path};
  bool xml = false, seven = IsFile(path / "camera-intrinsics.txt"), pcl = false;
  for (fs::directory_iterator it(path, ec), end; !ec && it != end && !xml && !seven;
       it.increment(ec)) {
    const std::string n = it->path().filename().string();
    if (n.ends_with("_camera.xml")) xml = true;
    if (n.starts_with("frame-") && n.ends_with(".depth.png")) seven = true;
    const std::string low = Lower(n);
    if (n.starts_with("frame_") && (low.ends_with("_depth.tiff") || low.ends_with("_depth.tif") ||
                                    low.ends_with("_depth.png") || low.ends_with("_depth.pgm")))
      pcl = true;
  }
  if (seven) return Detected{"7scenes", path};
  if (xml) return Detected{"opencv-xml", path};
  if (pcl) return Detected{"pcl-image-grabber", path};
  if (IsDir(path / "depth") &&
      (IsDir(path / "color") || IsDir(path / "image") || IsDir(path / "rgb"))) {
    if (IsFile(path / "pose.txt")) return Detected{"icl-nuim-poses", path};
    return Detected{"redwood", path};
  }
  // A folder that holds exactly one source folder (Open3D's test data keeps its sequence in RGBD/).
  if (depth == 0) {
    std::vector<Detected> inside;
    for (fs::directory_iterator it(path, ec), end; !ec && it != end; it.increment(ec)) {
      if (!IsDir(it->path())) continue;
      auto d = Detect(it->path(), 1);
      if (d) inside.push_back(*d);
    }
    if (inside.size() == 1) return inside.front();
  }
  return MakeError(ErrorCode::kNotFound, fmt::format("{}: no RGB-D source found (looked for a rig "
                                                     "folder, TUM, ICL-NUIM, 7-Scenes, Redwood, "
                                                     "OpenCV-XML and PCL image-grabber layouts; "
                                                     "see docs/formats.md)",
                                                     path.string()));
}

SourceMeta RigFolderMeta(const RigFolderSource& src) {
  SourceMeta m;
  m.format = "rig-folder";
  m.frames = src.size();
  m.frames_with_ground_truth = src.frames_with_ground_truth();
  m.has_ground_truth = m.frames_with_ground_truth > 0;
  bool first = true;
  for (const RigFolderEntry& e : src.entries()) {
    if (!e.color.empty()) m.has_color = true;
    if (!e.mask.empty()) m.has_masks = true;
    if (first || e.t_capture_ns < m.t_first_ns) m.t_first_ns = e.t_capture_ns;
    if (first || e.t_capture_ns > m.t_last_ns) m.t_last_ns = e.t_capture_ns;
    first = false;
  }
  return m;
}

Expected<OpenedSource> OpenDetected(const Detected& d, const SourceOptions& options) {
  const std::string& f = d.format;
  if (f == "rig-folder") {
    TELEMESH_ASSIGN_OR_RETURN(auto src, RigFolderSource::Open(d.path));
    OpenedSource out;
    out.meta = RigFolderMeta(*src);
    out.source = std::move(src);
    return out;
  }
  if (f == "tum") return OpenTumFolder(d.path, options, false);
  if (f == "icl-nuim") return OpenTumFolder(d.path, options, true);
  if (f == "icl-nuim-poses") return OpenIclPoseFolder(d.path, options);
  if (f == "7scenes") return Open7ScenesFolder(d.path, options);
  if (f == "redwood") return OpenRedwoodFolder(d.path, options);
  if (f == "opencv-xml") return OpenOpenCvXmlFolder(d.path, options);
  if (f == "pcl-image-grabber") return OpenPclImageGrabberFolder(d.path, options);
  if (f == "azure-kinect-mkv") return OpenAzureKinectMkv(d.path, options);
  if (f == "openni2") return OpenOpenNi2(d.path.string(), true, options);
  // An organized Lidar scan (one row per beam) is no camera's depth grid: say so before the
  // intrinsics fit fails on it.
  TELEMESH_ASSIGN_OR_RETURN(PcdCloud pcd, ReadPcd(d.path));
  if (IsLidarPcd(pcd)) {
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("{}: a Lidar scan ({} x {} points{}), not an RGB-D source; read it with the "
                    "Lidar and fleet commands (`telemesh info {}` describes it)",
                    d.path.string(), pcd.width, pcd.height,
                    std::find(pcd.fields.begin(), pcd.fields.end(), "ring") != pcd.fields.end()
                        ? ", ring field"
                        : "",
                    d.path.string()));
  }
  return OpenOrganizedPcd(d.path, options);
}

}  // namespace

const std::vector<std::string>& SourceFormats() {
  static const std::vector<std::string> formats = {
      "rig-folder", "tum",        "icl-nuim",          "icl-nuim-poses", "7scenes",
      "redwood",    "opencv-xml", "pcl-image-grabber", "pcd-organized",  "azure-kinect-mkv",
      "openni2"};
  return formats;
}

// "openni2://[URI]" names a live device, "oni://FILE" a recording.
constexpr std::string_view kOpenNi2Url = "openni2://", kOniUrl = "oni://";

Expected<std::string> DetectSourceFormat(const fs::path& path) {
  const std::string p = path.string();
  if (p.starts_with(kOpenNi2Url) || p.starts_with(kOniUrl)) return std::string("openni2");
  TELEMESH_ASSIGN_OR_RETURN(Detected d, Detect(path, 0));
  return d.format;
}

Expected<OpenedSource> OpenSourceWithMeta(const fs::path& path, const SourceOptions& options) {
  const std::string p = path.string();
  if (p.starts_with(kOpenNi2Url)) return OpenOpenNi2(p.substr(kOpenNi2Url.size()), false, options);
  if (p.starts_with(kOniUrl)) return OpenOpenNi2(p.substr(kOniUrl.size()), true, options);
  Detected d{options.format, path};
  if (d.format.empty()) {
    TELEMESH_ASSIGN_OR_RETURN(d, Detect(path, 0));
  } else if (std::find(SourceFormats().begin(), SourceFormats().end(), d.format) ==
             SourceFormats().end()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("unknown source format '{}' (known: {})", d.format,
                                 fmt::join(SourceFormats(), ", ")));
  }
  TELEMESH_ASSIGN_OR_RETURN(OpenedSource out, OpenDetected(d, options));
  if (d.path != path)
    out.meta.notes.insert(out.meta.notes.begin(),
                          fmt::format("the sequence is in {}", d.path.string()));
  return out;
}

Expected<std::unique_ptr<FrameSource>> OpenSource(const fs::path& path,
                                                  const SourceOptions& options) {
  TELEMESH_ASSIGN_OR_RETURN(OpenedSource s, OpenSourceWithMeta(path, options));
  return std::move(s.source);
}

}  // namespace telemesh::io
