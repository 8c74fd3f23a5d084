#include "telemesh/fleet/uplink.hpp"

#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"

namespace telemesh::fleet {
namespace {

constexpr std::uint8_t kUplinkMagic[4] = {'T', 'M', 'U', 'P'};
constexpr std::uint16_t kHasGeo = 1;
constexpr std::uint32_t kMaxSection = 1u << 28;  // 256 MiB per Lidar or image section

template <typename T>
void PutUplink(std::vector<std::uint8_t>& o, T v) {
  const auto* b = reinterpret_cast<const std::uint8_t*>(&v);
  o.insert(o.end(), b, b + sizeof(T));
}
void PutPose(std::vector<std::uint8_t>& o, const Transform3d& T) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) PutUplink<double>(o, T.R(r, c));
  for (int k = 0; k < 3; ++k) PutUplink<double>(o, T.t(k));
}

Unexpected UplinkError(const std::string& what) {
  return MakeError(ErrorCode::kCorrupt, "uplink: " + what);
}

class UplinkReader {
 public:
  explicit UplinkReader(std::span<const std::uint8_t> b) : b_(b) {}
  template <typename T>
  Expected<T> Get(const char* field) {
    if (b_.size() - pos_ < sizeof(T)) {
      return UplinkError(
          fmt::format("{} at byte {}: message ends at {} (truncated)", field, pos_, b_.size()));
    }
    T v;
    std::memcpy(&v, b_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  Expected<double> Finite(const char* field) {
    TELEMESH_ASSIGN_OR_RETURN(double v, Get<double>(field));
    if (!std::isfinite(v))
      return UplinkError(fmt::format("{} is {}, not a finite number", field, v));
    return v;
  }
  Expected<Transform3d> Pose(const char* field) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        TELEMESH_ASSIGN_OR_RETURN(m(r, c), Finite(field));
      }
    for (int k = 0; k < 3; ++k) {
      TELEMESH_ASSIGN_OR_RETURN(m(k, 3), Finite(field));
    }
    auto T = Transform3d::FromMatrixChecked(m, 1e-6);
    if (!T) return UplinkError(fmt::format("{}: {}", field, T.error().message));
    return *T;
  }
  Expected<std::span<const std::uint8_t>> Section(const char* field) {
    TELEMESH_ASSIGN_OR_RETURN(std::uint32_t n, Get<std::uint32_t>(field));
    if (n > kMaxSection || n > b_.size() - pos_) {
      return UplinkError(
          fmt::format("{} size {} bytes, {} left in the message", field, n, b_.size() - pos_));
    }
    auto s = b_.subspan(pos_, n);
    pos_ += n;
    return s;
  }
  std::size_t left() const { return b_.size() - pos_; }

 private:
  std::span<const std::uint8_t> b_;
  std::size_t pos_ = 0;
};

}  // namespace

Expected<std::vector<std::uint8_t>> EncodeUplink(const RobotFrame& f, const UplinkConfig& cfg) {
  if (cfg.jpeg_quality < 1 || cfg.jpeg_quality > 100) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("uplink: JPEG quality {} is not 1-100", cfg.jpeg_quality));
  }
  if (f.images.size() > static_cast<std::size_t>(kUplinkMaxImages)) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("uplink: {} images (at most {})",
                                                              f.images.size(), kUplinkMaxImages));
  }
  std::vector<std::uint8_t> out(kUplinkMagic, kUplinkMagic + 4);
  PutUplink<std::uint16_t>(out, kUplinkVersion);
  PutUplink<std::uint16_t>(out, f.has_geo ? kHasGeo : 0);
  PutUplink<std::uint32_t>(out, f.robot);
  PutUplink<std::uint64_t>(out, f.seq);
  PutUplink<double>(out, f.t_s);
  if (f.has_geo) {
    for (double v : {f.geo.lat_deg, f.geo.lon_deg, f.geo.alt_m, f.geo.q_enu_base.w(),
                     f.geo.q_enu_base.x(), f.geo.q_enu_base.y(), f.geo.q_enu_base.z()})
      PutUplink<double>(out, v);
  }
  PutPose(out, f.T_world_base);
  for (int k = 0; k < 3; ++k) PutUplink<double>(out, f.velocity_world(k));
  PutPose(out, f.T_base_lidar);
  TELEMESH_ASSIGN_OR_RETURN(auto lidar, EncodeLidarScan(f.scan, cfg.lidar));
  PutUplink<std::uint32_t>(out, static_cast<std::uint32_t>(lidar.size()));
  out.insert(out.end(), lidar.begin(), lidar.end());
  PutUplink<std::uint16_t>(out, static_cast<std::uint16_t>(f.images.size()));
  for (std::size_t i = 0; i < f.images.size(); ++i) {
    const RobotImage& im = f.images[i];
    const PinholeIntrinsics& K = im.model.intrinsics;
    if (im.image.width() != K.width || im.image.height() != K.height) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("uplink: image {} is {}x{}, its camera model {}x{}", i,
                                   im.image.width(), im.image.height(), K.width, K.height));
    }
    PutUplink<std::int32_t>(out, im.camera);
    PutUplink<double>(out, im.t_s);
    PutUplink<std::int32_t>(out, K.width);
    PutUplink<std::int32_t>(out, K.height);
    for (double v : {K.fx, K.fy, K.cx, K.cy}) PutUplink<double>(out, v);
    const Distortion& d = im.model.distortion;
    for (double v : {d.k1, d.k2, d.p1, d.p2, d.k3, d.k4, d.k5, d.k6}) PutUplink<double>(out, v);
    PutPose(out, im.T_base_cam);
    TELEMESH_ASSIGN_OR_RETURN(auto jpeg, io::EncodeJpeg(im.image.view(), cfg.jpeg_quality));
    PutUplink<std::uint32_t>(out, static_cast<std::uint32_t>(jpeg.size()));
    out.insert(out.end(), jpeg.begin(), jpeg.end());
  }
  return out;
}

Expected<RobotFrame> DecodeUplink(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < 8 || std::memcmp(bytes.data(), kUplinkMagic, 4) != 0)
    return UplinkError(fmt::format("{} bytes do not start with TMUP", bytes.size()));
  UplinkReader rd(bytes.subspan(4));
  TELEMESH_ASSIGN_OR_RETURN(std::uint16_t version, rd.Get<std::uint16_t>("version"));
  if (version != kUplinkVersion) {
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("uplink: version {} (this build reads {})", version, kUplinkVersion));
  }
  TELEMESH_ASSIGN_OR_RETURN(std::uint16_t flags, rd.Get<std::uint16_t>("flags"));
  if (flags & ~kHasGeo) return UplinkError(fmt::format("flags 0x{:04X} has unknown bits", flags));
  RobotFrame f;
  TELEMESH_ASSIGN_OR_RETURN(f.robot, rd.Get<std::uint32_t>("robot"));
  TELEMESH_ASSIGN_OR_RETURN(f.seq, rd.Get<std::uint64_t>("seq"));
  TELEMESH_ASSIGN_OR_RETURN(f.t_s, rd.Finite("t"));
  f.has_geo = (flags & kHasGeo) != 0;
  if (f.has_geo) {
    TELEMESH_ASSIGN_OR_RETURN(f.geo.lat_deg, rd.Finite("geo.lat"));
    TELEMESH_ASSIGN_OR_RETURN(f.geo.lon_deg, rd.Finite("geo.lon"));
    TELEMESH_ASSIGN_OR_RETURN(f.geo.alt_m, rd.Finite("geo.alt"));
    if (std::abs(f.geo.lat_deg) > 90 || std::abs(f.geo.lon_deg) > 180)
      return UplinkError(fmt::format("geo: latitude {} / longitude {} out of range", f.geo.lat_deg,
                                     f.geo.lon_deg));
    double q[4];
    for (double& v : q) {
      TELEMESH_ASSIGN_OR_RETURN(v, rd.Finite("geo.q_enu_base"));
    }
    const Eigen::Quaterniond qq(q[0], q[1], q[2], q[3]);
    if (std::abs(qq.norm() - 1.0) > 1e-6)
      return UplinkError(fmt::format("geo.q_enu_base has norm {}, not 1", qq.norm()));
    f.geo.q_enu_base = qq;
  }
  TELEMESH_ASSIGN_OR_RETURN(f.T_world_base, rd.Pose("T_world_base"));
  for (int k = 0; k < 3; ++k) {
    TELEMESH_ASSIGN_OR_RETURN(f.velocity_world(k), rd.Finite("velocity_world"));
  }
  TELEMESH_ASSIGN_OR_RETURN(f.T_base_lidar, rd.Pose("T_base_lidar"));
  TELEMESH_ASSIGN_OR_RETURN(auto lidar, rd.Section("lidar section"));
  auto scan = DecodeLidarScan(lidar);
  if (!scan) return Unexpected(scan.error().WithContext("uplink: lidar section"));
  f.scan = std::move(*scan);
  TELEMESH_ASSIGN_OR_RETURN(std::uint16_t images, rd.Get<std::uint16_t>("image count"));
  if (images > kUplinkMaxImages)
    return UplinkError(fmt::format("image count {} is more than {}", images, kUplinkMaxImages));
  f.images.resize(images);
  for (std::size_t i = 0; i < images; ++i) {
    RobotImage& im = f.images[i];
    const std::string at = fmt::format("image {}", i);
    TELEMESH_ASSIGN_OR_RETURN(im.camera, rd.Get<std::int32_t>("image camera"));
    TELEMESH_ASSIGN_OR_RETURN(im.t_s, rd.Finite("image t"));
    PinholeIntrinsics& K = im.model.intrinsics;
    TELEMESH_ASSIGN_OR_RETURN(K.width, rd.Get<std::int32_t>("image width"));
    TELEMESH_ASSIGN_OR_RETURN(K.height, rd.Get<std::int32_t>("image height"));
    TELEMESH_ASSIGN_OR_RETURN(K.fx, rd.Finite("image fx"));
    TELEMESH_ASSIGN_OR_RETURN(K.fy, rd.Finite("image fy"));
    TELEMESH_ASSIGN_OR_RETURN(K.cx, rd.Finite("image cx"));
    TELEMESH_ASSIGN_OR_RETURN(K.cy, rd.Finite("image cy"));
    Distortion& d = im.model.distortion;
    for (double* v : {&d.k1, &d.k2, &d.p1, &d.p2, &d.k3, &d.k4, &d.k5, &d.k6}) {
      TELEMESH_ASSIGN_OR_RETURN(*v, rd.Finite("image distortion"));
    }
    if (K.width < 1 || K.height < 1 || K.width > 16384 || K.height > 16384)
      return UplinkError(fmt::format("{}: size {}x{} is not in 1..16384", at, K.width, K.height));
    if (auto st = im.model.Validate(); !st)
      return Unexpected(st.error().WithContext("uplink: " + at));
    TELEMESH_ASSIGN_OR_RETURN(im.T_base_cam, rd.Pose("image T_base_cam"));
    TELEMESH_ASSIGN_OR_RETURN(auto jpeg, rd.Section("image JPEG"));
    im.image = ColorImage(K.width, K.height);
    if (auto st = io::DecodeJpegInto(jpeg, im.image.view()); !st)
      return Unexpected(st.error().WithContext("uplink: " + at));
  }
  if (rd.left() != 0) return UplinkError(fmt::format("{} bytes after the last image", rd.left()));
  return f;
}

}  // namespace telemesh::fleet
