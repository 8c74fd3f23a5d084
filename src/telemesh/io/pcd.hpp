// PCD (PCL's Point Cloud Data, v0.5-v0.7): ascii, binary and binary_compressed (LZF), organized or
// not. Decoders distrust their input: header sizes are checked against the data before anything is
// allocated, and every defect is an Error naming the field or line.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh::io {

enum class PcdEncoding { kAscii, kBinary, kBinaryCompressed };

// A PCD cloud as stored. Organized clouds (height > 1) keep every point in row-major order,
// non-finite ones included (PCL marks invalid points with NaN), so `cloud` may not pass
// PointCloud::Validate; see DropNonFinite.
struct PcdCloud {
  int width = 0;   // points per row (all points when height == 1)
  int height = 1;  // rows; > 1 for organized clouds (one row per image row)
  PointCloud
      cloud;  // x y z -> positions, normal_x/y/z -> normals, rgb/rgba -> colors, label -> labels
  std::vector<float> intensity;  // the `intensity` field, or empty
  // Lidar fields (Velodyne and Ouster drivers, io::EncodeLidarPcd), each empty when absent:
  std::vector<std::uint16_t> ring;  // `ring`
  std::vector<float> azimuth_deg;   // `azimuth` (degrees)
  // `t` or `time` in seconds; `t` of integer type is Ouster's nanoseconds; `timestamp` (absolute
  // seconds) is made relative to its smallest value.
  std::vector<double> time_s;
  Transform3d viewpoint;  // VIEWPOINT (sensor pose in the cloud's frame), identity when absent
  std::vector<std::string> fields;  // every field name in the file, including those not kept above
  PcdEncoding encoding = PcdEncoding::kBinary;

  bool organized() const { return height > 1; }
};

// What a PCD header says, without reading the points (for `telemesh info` on many files).
struct PcdHeader {
  std::string version;
  std::vector<std::string> fields;
  std::int64_t width = 0, height = 0, points = 0;
  PcdEncoding encoding = PcdEncoding::kAscii;
  std::size_t data_offset = 0;  // byte offset of the data after the DATA line
};

Expected<PcdHeader> ParsePcdHeader(std::span<const std::uint8_t> bytes);
Expected<PcdCloud> DecodePcd(std::span<const std::uint8_t> bytes);
// The error names the file.
Expected<PcdCloud> ReadPcd(const std::filesystem::path& path);
Expected<PcdHeader> ReadPcdHeader(const std::filesystem::path& path);

// Writes x y z [normal_x normal_y normal_z] [rgb (packed float)] [intensity] [label] as present.
// Floats are written round-trip exact in ascii too, so DecodePcd(EncodePcd(c)) reproduces c (NaN
// points of organized clouds included). Preconditions checked: width * height == positions.size();
// attributes empty or sized like positions.
Expected<std::vector<std::uint8_t>> EncodePcd(const PcdCloud& cloud,
                                              PcdEncoding encoding = PcdEncoding::kBinary);
Status WritePcd(const std::filesystem::path& path, const PcdCloud& cloud,
                PcdEncoding encoding = PcdEncoding::kBinary);
// An unorganized PcdCloud (width = size, height = 1) around a plain cloud.
PcdCloud ToPcd(const PointCloud& cloud);

// The finite points of a (possibly organized) cloud, with their attributes.
PointCloud DropNonFinite(const PointCloud& cloud);

}  // namespace telemesh::io
