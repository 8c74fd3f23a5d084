#include "telemesh/io/lidar.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"

namespace telemesh::io {

void LidarScan::Clear() {
  cloud.Clear();
  intensity.clear();
  ring.clear();
  azimuth_deg.clear();
  time_s.clear();
}

Expected<LidarScan> DecodeLidarBin(std::span<const std::uint8_t> bytes, LidarBinLayout layout) {
  const std::size_t floats = layout == LidarBinLayout::kKitti ? 4 : 5;
  const std::size_t stride = floats * sizeof(float);
  if (bytes.size() % stride != 0) {
    return MakeError(
        ErrorCode::kCorrupt,
        fmt::format(
            "{} bytes is not a whole number of {}-byte points ({} bytes left over; truncated, or "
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
      s.ring[i] =
          static_cast<std::uint8_t>(std::isfinite(v[4]) && v[4] >= 0 && v[4] < 256 ? v[4] : 0);
    }
  }
  return s;
}

LidarBinLayout LidarLayoutForPath(const std::filesystem::path& path) {
  const std::string name = path.filename().string();
  return name.size() > 8 && name.ends_with(".pcd.bin") ? LidarBinLayout::kNuscenes
                                                       : LidarBinLayout::kKitti;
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
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("{}: {} intensities for {} points", path.string(), scan.intensity.size(), n));
  }
  std::vector<std::uint8_t> out(n * 16);
  for (std::size_t i = 0; i < n; ++i) {
    const float v[4] = {scan.cloud.positions[i].x(), scan.cloud.positions[i].y(),
                        scan.cloud.positions[i].z(),
                        scan.intensity.empty() ? 0.0f : scan.intensity[i]};
    std::memcpy(out.data() + i * 16, v, 16);
  }
  return WriteFileAtomic(path, out);
}

Expected<std::vector<std::uint8_t>> EncodeLidarPcd(const LidarScan& scan) {
  const std::size_t n = scan.cloud.size();
  const auto check = [n](std::size_t size, const char* what) -> Status {
    if (size != 0 && size != n) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("Lidar PCD: {} {} values for {} points", size, what, n));
    }
    return {};
  };
  TELEMESH_RETURN_IF_ERROR(check(scan.intensity.size(), "intensity"));
  TELEMESH_RETURN_IF_ERROR(check(scan.ring.size(), "ring"));
  TELEMESH_RETURN_IF_ERROR(check(scan.azimuth_deg.size(), "azimuth"));
  TELEMESH_RETURN_IF_ERROR(check(scan.time_s.size(), "t"));
  TELEMESH_RETURN_IF_ERROR(check(scan.cloud.labels.size(), "label"));
  std::string fields = "x y z", sizes = "4 4 4", types = "F F F", counts = "1 1 1";
  std::size_t stride = 12;
  const auto add = [&](bool present, const char* name, char type, int size) {
    if (!present) return;
    fields.append(" ").append(name);
    sizes.append(" ").append(std::to_string(size));
    types.append(" ").push_back(type);
    counts.append(" 1");
    stride += static_cast<std::size_t>(size);
  };
  add(!scan.intensity.empty(), "intensity", 'F', 4);
  add(!scan.ring.empty(), "ring", 'U', 2);
  add(!scan.azimuth_deg.empty(), "azimuth", 'F', 4);
  add(!scan.time_s.empty(), "t", 'F', 4);
  add(!scan.cloud.labels.empty(), "label", 'U', 1);
  const std::string header = fmt::format(
      "# .PCD v0.7 - Point Cloud Data file format (telemesh Lidar scan)\nVERSION 0.7\nFIELDS "
      "{}\nSIZE {}\n"
      "TYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA binary\n",
      fields, sizes, types, counts, n, n);
  std::vector<std::uint8_t> out(header.size() + n * stride);
  std::memcpy(out.data(), header.data(), header.size());
  std::uint8_t* p = out.data() + header.size();
  for (std::size_t i = 0; i < n; ++i) {
    std::memcpy(p, scan.cloud.positions[i].data(), 12);
    p += 12;
    if (!scan.intensity.empty()) {
      std::memcpy(p, &scan.intensity[i], 4);
      p += 4;
    }
    if (!scan.ring.empty()) {
      const auto r = static_cast<std::uint16_t>(scan.ring[i]);
      std::memcpy(p, &r, 2);
      p += 2;
    }
    if (!scan.azimuth_deg.empty()) {
      std::memcpy(p, &scan.azimuth_deg[i], 4);
      p += 4;
    }
    if (!scan.time_s.empty()) {
      std::memcpy(p, &scan.time_s[i], 4);
      p += 4;
    }
    if (!scan.cloud.labels.empty()) *p++ = scan.cloud.labels[i];
  }
  return out;
}

Status WriteLidarPcd(const std::filesystem::path& path, const LidarScan& scan) {
  auto bytes = EncodeLidarPcd(scan);
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

bool IsLidarPcd(const PcdCloud& pcd) {
  if (std::find(pcd.fields.begin(), pcd.fields.end(), "ring") != pcd.fields.end()) return true;
  if (!pcd.organized()) return false;
  // A depth camera sees everything in front of it; a spinning Lidar sees all around, mostly near
  // the horizon.
  std::size_t finite = 0, up = 0, down = 0;
  for (const Eigen::Vector3f& p : pcd.cloud.positions) {
    if (!p.allFinite() || p.isZero()) continue;
    ++finite;
    const float r = p.norm();
    if (p.z() > 0.2f * r) ++up;
    if (p.z() < -0.2f * r) ++down;
  }
  return finite > 0 && static_cast<double>(std::max(up, down)) < 0.9 * static_cast<double>(finite);
}

LidarScan LidarScanFromPcd(const PcdCloud& pcd) {
  const PointCloud& c = pcd.cloud;
  const std::size_t n = c.size();
  // Rings: the field, else the row of an organized cloud (up to 256 rows).
  std::vector<int> ring;
  if (pcd.ring.size() == n) {
    ring.assign(pcd.ring.begin(), pcd.ring.end());
  } else if (pcd.organized() && pcd.height <= 256 && pcd.width > 0) {
    ring.resize(n);
    for (std::size_t i = 0; i < n; ++i)
      ring[i] = static_cast<int>(i / static_cast<std::size_t>(pcd.width));
  }
  const auto keep = [&](std::size_t i) {
    const Eigen::Vector3f& p = c.positions[i];
    return p.allFinite() && !p.isZero();
  };
  bool flip = false;
  int max_ring = 0;
  if (!ring.empty()) {
    // Ring 0 must be the lowest beam: compare the mean elevation of the lowest and highest numbers.
    int lo = 1 << 30, hi = -1;
    for (std::size_t i = 0; i < n; ++i)
      if (keep(i)) lo = std::min(lo, ring[i]), hi = std::max(hi, ring[i]);
    double el_lo = 0, el_hi = 0;
    std::size_t n_lo = 0, n_hi = 0;
    for (std::size_t i = 0; i < n && hi > lo; ++i) {
      if (!keep(i)) continue;
      const Eigen::Vector3f& p = c.positions[i];
      const double el = std::asin(std::clamp(static_cast<double>(p.z() / p.norm()), -1.0, 1.0));
      if (ring[i] == lo) el_lo += el, ++n_lo;
      if (ring[i] == hi) el_hi += el, ++n_hi;
    }
    flip = n_lo > 0 && n_hi > 0 &&
           el_lo / static_cast<double>(n_lo) > el_hi / static_cast<double>(n_hi);
    max_ring = std::max(hi, 0);
    if (max_ring > 255) ring.clear();  // LidarScan rings are 8-bit
  }
  LidarScan s;
  for (std::size_t i = 0; i < n; ++i) {
    if (!keep(i)) continue;
    s.cloud.positions.push_back(c.positions[i]);
    if (!c.labels.empty()) s.cloud.labels.push_back(c.labels[i]);
    if (!pcd.intensity.empty()) s.intensity.push_back(pcd.intensity[i]);
    if (!ring.empty())
      s.ring.push_back(static_cast<std::uint8_t>(flip ? max_ring - ring[i] : ring[i]));
    if (!pcd.azimuth_deg.empty()) s.azimuth_deg.push_back(pcd.azimuth_deg[i]);
    if (!pcd.time_s.empty()) s.time_s.push_back(static_cast<float>(pcd.time_s[i]));
  }
  return s;
}

Expected<LidarScan> ReadLidarPcd(const std::filesystem::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(PcdCloud pcd, ReadPcd(path));
  if (!IsLidarPcd(pcd)) {
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("{}: not a Lidar scan (no ring field, and an {} cloud of points "
                                 "in front of one camera)",
                                 path.string(), pcd.organized() ? "organized" : "unorganized"));
  }
  return LidarScanFromPcd(pcd);
}

}  // namespace telemesh::io
