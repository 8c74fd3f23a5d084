#include "telemesh/io/lidar.hpp"

#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"

namespace telemesh::io {

Expected<LidarScan> DecodeLidarBin(std::span<const std::uint8_t> bytes, LidarBinLayout layout) {
  const std::size_t floats = layout == LidarBinLayout::kKitti ? 4 : 5;
  const std::size_t stride = floats * sizeof(float);
  if (bytes.size() % stride != 0) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{} bytes is not a whole number of {}-byte points ({} bytes left over; truncated, or "
                                 "not a {} scan)",
                                 bytes.size(), stride, bytes.size() % stride,
                                 layout == LidarBinLayout::kKitti ? "KITTI" : "nuScenes"));
  }
  const std::size_t n = bytes.size() / stride;
  LidarScan s;
  s.cloud.positions.resize(n);
  s.intensity.resize(n);
  if (layout == LidarBinLayout::kNuscenes) s.ring.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    float v[5];
    std::memcpy(v, bytes.data() + i * stride, stride);
    s.cloud.positions[i] = {v[0], v[1], v[2]};
    s.intensity[i] = v[3];
    if (layout == LidarBinLayout::kNuscenes) {
      s.ring[i] = static_cast<std::uint8_t>(std::isfinite(v[4]) && v[4] >= 0 && v[4] < 256 ? v[4] : 0);
    }
  }
  return s;
}

LidarBinLayout LidarLayoutForPath(const std::filesystem::path& path) {
  const std::string name = path.filename().string();
  return name.size() > 8 && name.ends_with(".pcd.bin") ? LidarBinLayout::kNuscenes : LidarBinLayout::kKitti;
}

Expected<LidarScan> ReadLidarBin(const std::filesystem::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  auto s = DecodeLidarBin(bytes, LidarLayoutForPath(path));
  if (!s) return Unexpected(s.error().WithContext(path.string()));
  return s;
}

Status WriteKittiBin(const std::filesystem::path& path, const LidarScan& scan) {
  const std::size_t n = scan.cloud.size();
  if (!scan.intensity.empty() && scan.intensity.size() != n) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: {} intensities for {} points", path.string(), scan.intensity.size(), n));
  }
  std::vector<std::uint8_t> out(n * 16);
  for (std::size_t i = 0; i < n; ++i) {
    const float v[4] = {scan.cloud.positions[i].x(), scan.cloud.positions[i].y(), scan.cloud.positions[i].z(),
                        scan.intensity.empty() ? 0.0f : scan.intensity[i]};
    std::memcpy(out.data() + i * 16, v, 16);
  }
  return WriteFileAtomic(path, out);
}

}  // namespace telemesh::io
