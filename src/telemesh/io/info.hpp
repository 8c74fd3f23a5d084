// What is at a path: an RGB-D source, a point cloud, a mesh, a Lidar scan, an image, a calibration
// or trajectory file, or a folder of such things. `telemesh info` prints this.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {

// Valid depth over a sample of frames (metres).
struct DepthStats {
  int frames_sampled = 0;
  double min_m = 0, max_m = 0, median_m = 0;
  double p01_m = 0, p99_m = 0;  // 1st and 99th percentiles: the range without the few outliers
  double valid_fraction = 0;    // of all pixels in the sampled frames
};

struct PathInfo {
  // "rgbd", "point_cloud", "mesh", "lidar_scan", "depth_image", "image", "camera", "trajectory",
  // "collection", "unsupported".
  std::string kind;
  std::string
      format;  // "7scenes", "pcd", "ply", "kitti-bin", "png", ... (SourceFormats() for rgbd)
  std::filesystem::path path;

  // kind == "rgbd"
  std::optional<SourceMeta> meta;
  Rig rig;
  std::optional<DepthStats> depth;

  // point clouds, meshes, scans, images
  std::int64_t points = 0;         // all points or vertices stored
  std::int64_t finite_points = 0;  // of which finite
  std::int64_t triangles = 0;
  int width = 0, height = 0;  // organized clouds and images
  std::vector<std::string> fields;
  std::string encoding;  // "ascii", "binary", "binary_compressed", "binary_little_endian", ...
  std::optional<Aabb> bounds;
  int bit_depth = 0;  // images

  std::vector<std::string> notes;
  std::vector<PathInfo> items;  // kind == "collection"
};

struct DescribeOptions {
  SourceOptions source;
  int depth_sample_frames = 10;  // evenly spaced frames decoded for DepthStats; 0 = none
  bool skip_bad =
      false;  // a sampled frame that fails to read is noted and left out instead of failing
};

// Files that cannot be read (corrupt, truncated) are errors; inside a folder, files of unknown type
// are skipped, but a known type that fails to read fails the whole description (naming the file).
Expected<PathInfo> DescribePath(const std::filesystem::path& path,
                                const DescribeOptions& options = {});

}  // namespace telemesh::io
