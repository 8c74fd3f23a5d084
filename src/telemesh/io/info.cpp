#include "telemesh/io/info.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/azure_kinect.hpp"
#include "telemesh/io/datasets.hpp"
#include "telemesh/io/depth_zstd.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/lidar.hpp"
#include "telemesh/io/obj.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/rig_folder.hpp"
#include "telemesh/io/trajectory.hpp"
#include "telemesh/io/velodyne.hpp"

namespace telemesh::io {
namespace fs = std::filesystem;
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

void PointStats(const std::vector<Eigen::Vector3f>& positions, PathInfo& info) {
  info.points = static_cast<std::int64_t>(positions.size());
  Aabb box;
  for (const auto& p : positions) {
    if (!p.allFinite()) continue;
    ++info.finite_points;
    box.Extend(p);
  }
  if (!box.Empty()) info.bounds = box;
}

// Depth histogram in millimetre bins up to 65.535 m, so percentiles cost no sort.
struct DepthAccumulator {
  std::vector<std::uint64_t> hist = std::vector<std::uint64_t>(65536, 0);
  std::uint64_t valid = 0, total = 0;
  int frames = 0;

  void Add(const DepthImage& d) {
    ++frames;
    const double mm_per_unit = 1000.0 / d.units_per_m;
    for (std::uint16_t v : d.raw.pixels()) {
      ++total;
      if (v == 0) continue;
      ++valid;
      hist[static_cast<std::size_t>(std::min(65535.0, std::round(v * mm_per_unit)))]++;
    }
  }
  DepthStats Stats() const {
    DepthStats s;
    s.frames_sampled = frames;
    s.valid_fraction = total ? static_cast<double>(valid) / static_cast<double>(total) : 0.0;
    if (!valid) return s;
    auto quantile = [&](double q) {
      const auto target = static_cast<std::uint64_t>(q * static_cast<double>(valid - 1));
      std::uint64_t seen = 0;
      for (std::size_t i = 0; i < hist.size(); ++i) {
        seen += hist[i];
        if (seen > target) return static_cast<double>(i) / 1000.0;
      }
      return 65.535;
    };
    s.min_m = quantile(0.0);
    s.max_m = quantile(1.0);
    s.median_m = quantile(0.5);
    s.p01_m = quantile(0.01);
    s.p99_m = quantile(0.99);
    return s;
  }
};

Status SampleDepth(FrameSource& src, int samples, PathInfo& info, bool skip_bad = false) {
  if (samples <= 0 || src.size() <= 0) return {};
  DepthAccumulator acc;
  const auto n = static_cast<std::size_t>(src.size());
  const std::size_t k = std::min<std::size_t>(n, static_cast<std::size_t>(samples));
  FrameSet set;
  auto* indexed = dynamic_cast<IndexedSource*>(&src);
  auto* rig = dynamic_cast<RigFolderSource*>(&src);
  for (std::size_t s = 0; s < k; ++s) {
    const std::size_t i = k == 1 ? 0 : s * (n - 1) / (k - 1);
    if (indexed || rig) {
      const Status st = indexed ? indexed->Read(i, set) : rig->Read(i, set);
      if (!st) {
        if (!skip_bad) return st;
        info.notes.push_back(
            fmt::format("depth sample skipped a bad frame: {}", st.error().message));
        continue;
      }
    } else {
      TELEMESH_ASSIGN_OR_RETURN(bool more, src.Next(set));
      if (!more) break;
    }
    for (const RGBDFrame& f : set.frames) acc.Add(f.depth);
  }
  info.depth = acc.Stats();
  return {};
}

Expected<PathInfo> DescribeSource(const fs::path& path, const DescribeOptions& opt) {
  SourceOptions so = opt.source;
  so.load_color = false;
  so.load_masks = false;
  TELEMESH_ASSIGN_OR_RETURN(OpenedSource s, OpenSourceWithMeta(path, so));
  PathInfo info;
  info.kind = "rgbd";
  info.path = path;
  info.format = s.meta.format;
  info.rig = s.source->rig();
  info.notes = s.meta.notes;
  TELEMESH_RETURN_IF_ERROR(SampleDepth(*s.source, opt.depth_sample_frames, info, opt.skip_bad));
  info.meta = std::move(s.meta);
  // has_color / has_masks come from the file lists, which load_color=false emptied: ask again
  // cheaply.
  if (opt.source.load_color || opt.source.load_masks) {
    TELEMESH_ASSIGN_OR_RETURN(OpenedSource full, OpenSourceWithMeta(path, opt.source));
    info.meta->has_color = full.meta.has_color;
    info.meta->has_masks = full.meta.has_masks;
  }
  return info;
}

// A file on its own; `known` is false for types info does not describe (skipped inside folders).
Expected<PathInfo> DescribeFile(const fs::path& path, const DescribeOptions& opt, bool& known) {
  known = true;
  PathInfo info;
  info.path = path;
  const std::string name = Lower(path.filename().string());
  const std::string ext = Lower(path.extension().string());
  if (name.ends_with(".pcd.bin") || ext == ".bin") {
    TELEMESH_ASSIGN_OR_RETURN(LidarScan scan, ReadLidarBin(path));
    info.kind = "lidar_scan";
    info.format = LidarLayoutForPath(path) == LidarBinLayout::kKitti ? "kitti-bin" : "nuscenes-bin";
    info.fields = LidarLayoutForPath(path) == LidarBinLayout::kKitti
                      ? std::vector<std::string>{"x", "y", "z", "reflectance"}
                      : std::vector<std::string>{"x", "y", "z", "intensity", "ring"};
    PointStats(scan.cloud.positions, info);
    return info;
  }
  if (ext == ".pcd") {
    TELEMESH_ASSIGN_OR_RETURN(PcdCloud pcd, ReadPcd(path));
    info.kind = "point_cloud";
    info.format = "pcd";
    info.width = pcd.width;
    info.height = pcd.height;
    info.fields = pcd.fields;
    info.encoding = pcd.encoding == PcdEncoding::kAscii    ? "ascii"
                    : pcd.encoding == PcdEncoding::kBinary ? "binary"
                                                           : "binary_compressed";
    if (IsLidarPcd(pcd)) {
      const LidarScan scan = LidarScanFromPcd(pcd);
      info.kind = "lidar_scan";
      PointStats(scan.cloud.positions, info);
      info.points = static_cast<std::int64_t>(pcd.cloud.size());
      int rings = 0;
      for (std::uint8_t r : scan.ring) rings = std::max(rings, r + 1);
      info.notes.push_back(
          pcd.organized()
              ? fmt::format("Lidar scan: {} rings x {} azimuth steps, {} points with a return "
                            "(NaN and zero points left out){}",
                            pcd.height, pcd.width, scan.cloud.size(),
                            scan.ring.empty() ? "" : "; ring 0 is the lowest beam")
              : fmt::format("Lidar scan: {} rings, {} points with a return", rings,
                            scan.cloud.size()));
      return info;
    }
    PointStats(pcd.cloud.positions, info);
    if (pcd.organized()) {
      TELEMESH_ASSIGN_OR_RETURN(OpenedSource s, OpenOrganizedPcd(path, opt.source));
      info.rig = s.source->rig();
      TELEMESH_RETURN_IF_ERROR(SampleDepth(*s.source, 1, info));
      info.notes = s.meta.notes;
      info.notes.insert(info.notes.begin(),
                        "organized: opens as a one-frame RGB-D source (format pcd-organized)");
      info.meta = std::move(s.meta);
    }
    return info;
  }
  if (ext == ".pcap") {
    Hdl32PcapReader reader;
    TELEMESH_RETURN_IF_ERROR(reader.Open(path));
    info.kind = "lidar_scan";
    info.format = "velodyne-hdl32e-pcap";
    info.fields = {"x", "y", "z", "intensity", "ring", "azimuth", "t"};
    LidarScan scan;
    std::vector<Eigen::Vector3f> all;
    std::int64_t revolutions = 0;
    for (;;) {
      TELEMESH_ASSIGN_OR_RETURN(bool more, reader.Next(scan));
      if (!more) break;
      ++revolutions;
      all.insert(all.end(), scan.cloud.positions.begin(), scan.cloud.positions.end());
    }
    PointStats(all, info);
    info.notes.push_back(
        fmt::format("{} revolutions from {} packets ({} not HDL-32E data on UDP port {}, skipped)",
                    revolutions, reader.packets(), reader.skipped_packets(), kHdl32DefaultPort));
    return info;
  }
  if (ext == ".ply") {
    TELEMESH_ASSIGN_OR_RETURN(PlyData ply, ReadPly(path));
    info.kind = ply.mesh.triangles.empty() ? "point_cloud" : "mesh";
    info.format = "ply";
    info.encoding = ply.format == PlyFormat::kAscii                ? "ascii"
                    : ply.format == PlyFormat::kBinaryLittleEndian ? "binary_little_endian"
                                                                   : "binary_big_endian";
    info.fields = ply.vertex_properties;
    info.triangles = static_cast<std::int64_t>(ply.mesh.num_triangles());
    PointStats(ply.mesh.positions, info);
    return info;
  }
  if (ext == ".obj") {
    TELEMESH_ASSIGN_OR_RETURN(ObjData obj, ReadObj(path));
    info.kind = obj.mesh.triangles.empty() ? "point_cloud" : "mesh";
    info.format = "obj";
    info.triangles = static_cast<std::int64_t>(obj.mesh.num_triangles());
    PointStats(obj.mesh.positions, info);
    info.points = static_cast<std::int64_t>(obj.obj_vertices);
    if (!obj.mesh.uvs.empty()) info.fields.push_back("uv");
    if (!obj.mesh.normals.empty()) info.fields.push_back("normal");
    if (!obj.mesh.colors.empty()) info.fields.push_back("color");
    return info;
  }
  if (ext == ".glb") {
    TELEMESH_ASSIGN_OR_RETURN(GltfMesh g, ReadGlb(path));
    info.kind = g.mesh.triangles.empty() ? "point_cloud" : "mesh";
    info.format = "glb";
    info.triangles = static_cast<std::int64_t>(g.mesh.num_triangles());
    PointStats(g.mesh.positions, info);
    if (!g.texture.empty())
      info.notes.push_back(fmt::format("texture {} x {}", g.texture.width(), g.texture.height()));
    return info;
  }
  if (ext == ".png") {
    TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
    auto png = DecodePng(bytes);
    if (!png) return Unexpected(png.error().WithContext(path.string()));
    info.format = "png";
    info.bit_depth = png->bit_depth;
    if (png->channels == 1 && png->bit_depth == 16) {
      info.kind = "depth_image";
      info.width = png->gray16.width();
      info.height = png->gray16.height();
      DepthAccumulator acc;
      acc.Add(DepthImage{std::move(png->gray16), 1000.0f});
      info.depth = acc.Stats();
      info.notes.push_back("16-bit: depth range assumes millimetres");
    } else {
      info.kind = "image";
      info.width = png->channels == 1 ? png->gray8.width() : png->rgb8.width();
      info.height = png->channels == 1 ? png->gray8.height() : png->rgb8.height();
    }
    return info;
  }
  if (ext == ".jpg" || ext == ".jpeg") {
    TELEMESH_ASSIGN_OR_RETURN(ColorImage img, ReadColorImage(path));
    info.kind = "image";
    info.format = "jpeg";
    info.width = img.width();
    info.height = img.height();
    info.bit_depth = 8;
    return info;
  }
  if (ext == ".tif" || ext == ".tiff" || ext == ".pgm" || ext == ".ppm") {
    TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
    const bool tiff = ext == ".tif" || ext == ".tiff";
    info.format = tiff ? "tiff" : ext == ".pgm" ? "pgm" : "ppm";
    auto depth = tiff ? DecodeTiffGray16(bytes) : DecodePgm16(bytes);
    if (depth) {
      info.kind = "depth_image";
      info.width = depth->width();
      info.height = depth->height();
      info.bit_depth = 16;
      DepthAccumulator acc;
      acc.Add(DepthImage{std::move(*depth), 1000.0f});
      info.depth = acc.Stats();
      info.notes.push_back("16-bit: depth range assumes millimetres");
      return info;
    }
    if (depth.error().code != ErrorCode::kUnsupported)
      return Unexpected(depth.error().WithContext(path.string()));
    // Not depth: a colour image, else the depth error says what the file is.
    auto color = tiff ? DecodeTiffRgb(bytes) : DecodePpmRgb(bytes);
    if (!color) return Unexpected(depth.error().WithContext(path.string()));
    info.kind = "image";
    info.width = color->width();
    info.height = color->height();
    info.bit_depth = 8;
    return info;
  }
  if (ext == ".oni")
    return DescribeSource(path, opt);  // errors clearly without OpenNI2 in the build
  if (name.ends_with(".depth.zst")) {
    DepthZstdHeader hd;
    TELEMESH_ASSIGN_OR_RETURN(Image<std::uint16_t> depth, ReadDepthZstd(path, &hd));
    info.kind = "depth_image";
    info.format = "depth-zstd";
    info.width = depth.width();
    info.height = depth.height();
    info.bit_depth = 16;
    DepthAccumulator acc;
    acc.Add(DepthImage{std::move(depth), hd.units_per_m});
    info.depth = acc.Stats();
    info.notes.push_back(fmt::format("depth scale {} units/m{}", hd.units_per_m,
                                     hd.predicted ? ", median-predicted" : ""));
    return info;
  }
  if (ext == ".mkv") {
    if (!AzureKinectMkvSupported()) {
      info.kind = "unsupported";
      info.format = "matroska";
      info.notes.push_back(
          "Azure Kinect .mkv recordings need FFmpeg (libavformat-dev), which this build lacks");
      return info;
    }
    return DescribeSource(path, opt);
  }
  if (ext == ".json" && name == "calibration.json") {
    // An Azure Kinect factory calibration: report it for the modes of the recording beside it, if
    // any.
    TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(path, 1 << 24));
    if (text.find("CalibrationInformation") != std::string::npos) {
      TELEMESH_ASSIGN_OR_RETURN(
          SensorCalibration cal,
          ParseAzureKinectCalibration(text, 640, 576, 1280, 720, path.string()));
      info.kind = "camera";
      info.format = "azure-kinect-calibration";
      info.rig.sensors.push_back(cal);
      info.notes.push_back(
          "Azure Kinect factory calibration, shown for depth NFOV unbinned (640 x 576) and colour "
          "720p");
      return info;
    }
  }
  if (ext == ".json") {
    TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(path, 1 << 24));
    const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
    if (j.is_discarded())
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not valid JSON", path.string()));
    info.kind = "camera";
    if (j.is_object() && j.contains("intrinsic_matrix")) {
      info.format = "open3d-intrinsics";
      const auto& m = j["intrinsic_matrix"];
      if (m.is_array() && m.size() == 9 && m[0].is_number() && m[4].is_number() &&
          m[6].is_number() && m[7].is_number()) {
        info.notes.push_back(fmt::format("fx {} fy {} cx {} cy {}", m[0].get<double>(),
                                         m[4].get<double>(), m[6].get<double>(),
                                         m[7].get<double>()));
      }
      if (j.contains("width") && j["width"].is_number_integer()) info.width = j["width"].get<int>();
      if (j.contains("height") && j["height"].is_number_integer())
        info.height = j["height"].get<int>();
      return info;
    }
    if (j.is_object() && j.contains("CalibrationInformation")) {
      info.format = "azure-kinect-calibration";
      info.notes.push_back(
          "Azure Kinect factory calibration (normalized Brown-Conrady; mode intrinsics not derived "
          "yet)");
      return info;
    }
    known = false;
    return info;
  }
  if (ext == ".log") {
    TELEMESH_ASSIGN_OR_RETURN(auto log, ReadRedwoodLog(path));
    info.kind = "trajectory";
    info.format = "redwood-log";
    info.points = static_cast<std::int64_t>(log.size());
    info.notes.push_back(fmt::format("{} entries (i j n + 4x4)", log.size()));
    return info;
  }
  if (ext == ".txt") {
    TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(path, 1 << 26));
    if (auto k = ParseKittiPoses(text, path.string()); k && !k->empty()) {
      info.kind = "trajectory";
      info.format = "kitti-poses";
      info.points = static_cast<std::int64_t>(k->size());
      info.notes.push_back(fmt::format("{} poses (3x4 row-major)", k->size()));
      return info;
    }
    if (auto t = ParseTumTrajectory(text, path.string()); t && !t->empty()) {
      info.kind = "trajectory";
      info.format = "tum";
      info.points = static_cast<std::int64_t>(t->size());
      return info;
    }
  }
  known = false;
  return info;
}

Expected<PathInfo> DescribeAny(const fs::path& path, const DescribeOptions& opt, int depth);

Expected<PathInfo> DescribeFolder(const fs::path& path, const DescribeOptions& opt, int depth) {
  if (DetectSourceFormat(path)) return DescribeSource(path, opt);
  PathInfo info;
  info.kind = "collection";
  info.format = "folder";
  info.path = path;
  std::vector<fs::path> entries;
  std::error_code ec;
  for (fs::directory_iterator it(path, ec), end; !ec && it != end; it.increment(ec))
    entries.push_back(it->path());
  if (ec)
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot list: {}", path.string(), ec.message()));
  std::sort(entries.begin(), entries.end());
  for (const fs::path& e : entries) {
    if (fs::is_directory(e, ec)) {
      if (depth >= 2) continue;
      TELEMESH_ASSIGN_OR_RETURN(PathInfo sub, DescribeFolder(e, opt, depth + 1));
      if (sub.kind != "collection" || !sub.items.empty()) info.items.push_back(std::move(sub));
      continue;
    }
    bool known = false;
    TELEMESH_ASSIGN_OR_RETURN(PathInfo item, DescribeFile(e, opt, known));
    if (known) info.items.push_back(std::move(item));
  }
  return info;
}

Expected<PathInfo> DescribeAny(const fs::path& path, const DescribeOptions& opt, int depth) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("{}: no such file or folder", path.string()));
  if (fs::is_directory(path, ec)) {
    TELEMESH_ASSIGN_OR_RETURN(PathInfo info, DescribeFolder(path, opt, depth));
    if (info.kind == "collection" && info.items.empty()) {
      return MakeError(
          ErrorCode::kNotFound,
          fmt::format("{}: nothing telemesh can read here (see docs/formats.md)", path.string()));
    }
    return info;
  }
  bool known = false;
  TELEMESH_ASSIGN_OR_RETURN(PathInfo info, DescribeFile(path, opt, known));
  if (!known)
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("{}: not a format telemesh reads", path.string()));
  return info;
}

}  // namespace

Expected<PathInfo> DescribePath(const fs::path& path, const DescribeOptions& options) {
  return DescribeAny(path, options, 0);
}

}  // namespace telemesh::io
