// Raw Lidar scans as datasets store them: KITTI Velodyne `.bin` (float32 x y z reflectance) and
// nuScenes
// `.pcd.bin` (float32 x y z intensity ring). Metres, in the sensor frame.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/io/pcd.hpp"

namespace telemesh::io {

struct LidarScan {
  PointCloud cloud;                // positions; labels (per-point class) or empty
  std::vector<float> intensity;    // KITTI reflectance 0-1, nuScenes intensity 0-255
  std::vector<std::uint8_t> ring;  // laser index (nuScenes), or empty
  std::vector<float> azimuth_deg;  // firing azimuth, or empty
  std::vector<float> time_s;       // firing time relative to the scan's start, or empty

  void Clear();
};

enum class LidarBinLayout { kKitti, kNuscenes };  // 4 or 5 float32 per point

// The byte count must be a whole number of points; the error says how many bytes are left over.
Expected<LidarScan> DecodeLidarBin(std::span<const std::uint8_t> bytes, LidarBinLayout layout);
// The layout follows the name: "*.pcd.bin" is nuScenes, any other "*.bin" is KITTI.
Expected<LidarScan> ReadLidarBin(const std::filesystem::path& path);
LidarBinLayout LidarLayoutForPath(const std::filesystem::path& path);
// KITTI layout (x y z intensity); intensity is 0 where the scan has none.
Status WriteKittiBin(const std::filesystem::path& path, const LidarScan& scan);

// Binary PCD (readable by PCL, Open3D and io::ReadPcd) with the fields the scan has, in this order:
// x y z (F4), intensity (F4), ring (U2), azimuth (F4, degrees), t (F4, seconds), label (U1).
// Precondition checked: every attribute empty or one per point.
Expected<std::vector<std::uint8_t>> EncodeLidarPcd(const LidarScan& scan);
Status WriteLidarPcd(const std::filesystem::path& path, const LidarScan& scan);

// Whether a PCD holds a Lidar scan rather than a camera's depth grid: it has a `ring` field, or it
// is organized and its points are not in front of one camera (fewer than 90 % of the finite
// points within 78 degrees of the +z or of the -z axis). Organized Lidar clouds (Velodyne and
// Ouster drivers) have one row per beam and one column per azimuth step.
bool IsLidarPcd(const PcdCloud& pcd);
// The scan in a PCD: the finite, non-zero points with intensity, labels, ring (the `ring` field,
// else an organized cloud's row), azimuth and time as the file has them. Rings are renumbered so
// that 0 is the lowest beam where the file counts from the top (Ouster).
LidarScan LidarScanFromPcd(const PcdCloud& pcd);
// ReadPcd + LidarScanFromPcd; kUnsupported naming the file when IsLidarPcd is false.
Expected<LidarScan> ReadLidarPcd(const std::filesystem::path& path);

}  // namespace telemesh::io
