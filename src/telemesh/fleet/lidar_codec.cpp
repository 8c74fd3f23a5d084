#include "telemesh/fleet/lidar_codec.hpp"

#include <zstd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <numbers>

#include <fmt/format.h>

namespace telemesh::fleet {
namespace {

constexpr std::uint8_t kCodecMagic[4] = {'T', 'M', 'L', 'C'};
constexpr std::uint8_t kVersion = 1;
constexpr std::size_t kHeaderBytes = 4 + 1 + 1 + 2 + 2 + 2 + 8 + 8 + 4 + 4;
constexpr std::uint64_t kMaxPoints = std::uint64_t{1} << 24;
constexpr std::uint64_t kMaxCells = std::uint64_t{1} << 24;
constexpr std::int64_t kAzUnits = 3'600'000;  // column azimuths in 1e-4 degree
constexpr double kDeg = std::numbers::pi / 180.0;

enum Flags : std::uint8_t {
  kIntensity = 1,
  kIntensityU8 = 2,
  kRing = 4,
  kAzimuth = 8,
  kTime = 16,
  kLabels = 32,
};

std::uint64_t ZigZag(std::int64_t v) {
  return (static_cast<std::uint64_t>(v) << 1) ^ static_cast<std::uint64_t>(v >> 63);
}
std::int64_t UnZigZag(std::uint64_t v) {
  return static_cast<std::int64_t>(v >> 1) ^ -static_cast<std::int64_t>(v & 1);
}
void PutVarint(std::vector<std::uint8_t>& o, std::uint64_t v) {
  while (v >= 0x80) {
    o.push_back(static_cast<std::uint8_t>(v | 0x80));
    v >>= 7;
  }
  o.push_back(static_cast<std::uint8_t>(v));
}
template <typename T>
void Put(std::vector<std::uint8_t>& o, T v) {
  const auto* b = reinterpret_cast<const std::uint8_t*>(&v);
  o.insert(o.end(), b, b + sizeof(T));
}

// Two's-complement addition: decoded residuals are untrusted, so sums wrap instead of overflowing
// (results out of range are then refused by the checks that follow).
std::int64_t WrapAdd(std::int64_t a, std::int64_t b) {
  return static_cast<std::int64_t>(static_cast<std::uint64_t>(a) + static_cast<std::uint64_t>(b));
}

// LOCO-I / JPEG-LS median edge detector (Weinberger et al. 2000) over the left (a), below (b) and
// diagonal (c) neighbours.
std::int64_t Med(std::int64_t a, std::int64_t b, std::int64_t c) {
  if (c >= std::max(a, b)) return std::min(a, b);
  if (c <= std::min(a, b)) return std::max(a, b);
  return a + b - c;
}

// Prediction state shared by encoder and decoder: per ring the last range seen (left neighbour)
// and what the ring below held in that same bin (the diagonal).
struct RangePredictor {
  explicit RangePredictor(int rings)
      : last(static_cast<std::size_t>(rings), -1), diag(static_cast<std::size_t>(rings), -1) {}
  // `below` is the range at (bin, ring - 1), or -1.
  std::int64_t Predict(int ring, std::int64_t below) const {
    const std::int64_t L = last[static_cast<std::size_t>(ring)];
    const std::int64_t D = diag[static_cast<std::size_t>(ring)];
    if (L >= 0 && below >= 0 && D >= 0) return Med(L, below, D);
    if (L >= 0) return L;
    if (below >= 0) return below;
    return prev;
  }
  void Update(int ring, std::int64_t q, std::int64_t below) {
    last[static_cast<std::size_t>(ring)] = q;
    diag[static_cast<std::size_t>(ring)] = below;
    prev = q;
  }
  std::vector<std::int64_t> last, diag;
  std::int64_t prev = 0;
};

Status PutChannel(std::vector<std::uint8_t>& out, std::span<const std::uint8_t> raw, int level) {
  Put<std::uint32_t>(out, static_cast<std::uint32_t>(raw.size()));
  if (raw.empty()) {
    Put<std::uint32_t>(out, 0);
    return {};
  }
  const std::size_t at = out.size();
  Put<std::uint32_t>(out, 0);
  const std::size_t bound = ZSTD_compressBound(raw.size());
  out.resize(at + 4 + bound);
  const std::size_t n = ZSTD_compress(out.data() + at + 4, bound, raw.data(), raw.size(), level);
  if (ZSTD_isError(n)) {
    return MakeError(ErrorCode::kInternal,
                     fmt::format("Lidar codec: zstd: {}", ZSTD_getErrorName(n)));
  }
  out.resize(at + 4 + n);
  const auto n32 = static_cast<std::uint32_t>(n);
  std::memcpy(out.data() + at, &n32, 4);
  return {};
}

class ChannelReader {
 public:
  explicit ChannelReader(std::span<const std::uint8_t> b) : b_(b) {}
  template <typename T>
  Expected<T> Get(const char* what) {
    if (b_.size() - pos_ < sizeof(T)) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("Lidar codec: {} at byte {} is past the end ({} bytes)", what,
                                   pos_, b_.size()));
    }
    T v;
    std::memcpy(&v, b_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  // A channel of exactly `expect` raw bytes, or at most `expect` when `exact` is false.
  Expected<std::vector<std::uint8_t>> Channel(const char* what, std::size_t expect, bool exact) {
    TELEMESH_ASSIGN_OR_RETURN(std::uint32_t raw, Get<std::uint32_t>(what));
    TELEMESH_ASSIGN_OR_RETURN(std::uint32_t packed, Get<std::uint32_t>(what));
    if ((exact && raw != expect) || raw > expect) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("Lidar codec: channel {} holds {} bytes, expected {}{}", what,
                                   raw, exact ? "" : "at most ", expect));
    }
    if (packed > b_.size() - pos_) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("Lidar codec: channel {}: {} packed bytes, {} left (truncated)",
                                   what, packed, b_.size() - pos_));
    }
    if (raw > 0) {
      const unsigned long long declared = ZSTD_getFrameContentSize(b_.data() + pos_, packed);
      if (declared != raw) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("Lidar codec: channel {}: zstd frame declares {} bytes, the "
                                     "channel {}",
                                     what, static_cast<long long>(declared), raw));
      }
    }
    std::vector<std::uint8_t> out(raw);
    if (raw > 0) {
      const std::size_t n = ZSTD_decompress(out.data(), raw, b_.data() + pos_, packed);
      if (ZSTD_isError(n) || n != raw) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("Lidar codec: channel {}: zstd data is corrupt ({})", what,
                                     ZSTD_isError(n) ? ZSTD_getErrorName(n) : "short"));
      }
    } else if (packed != 0) {
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("Lidar codec: channel {}: {} packed bytes for none", what, packed));
    }
    pos_ += packed;
    return out;
  }
  std::size_t pos() const { return pos_; }

 private:
  std::span<const std::uint8_t> b_;
  std::size_t pos_ = 0;
};

class VarintReader {
 public:
  VarintReader(const std::vector<std::uint8_t>& b, const char* what) : b_(b), what_(what) {}
  Expected<std::int64_t> Next() {
    std::uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (pos_ >= b_.size()) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("Lidar codec: channel {} ends early", what_));
      }
      const std::uint8_t byte = b_[pos_++];
      v |= static_cast<std::uint64_t>(byte & 0x7F) << shift;
      if ((byte & 0x80) == 0) return UnZigZag(v);
    }
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("Lidar codec: channel {}: varint longer than 64 bits", what_));
  }

 private:
  const std::vector<std::uint8_t>& b_;
  const char* what_;
  std::size_t pos_ = 0;
};

Eigen::Vector3d Ray(double az_deg, double el_deg) {
  const double a = az_deg * kDeg, e = el_deg * kDeg;
  return {std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e)};
}

}  // namespace

Expected<std::vector<std::uint8_t>> EncodeLidarScan(const io::LidarScan& scan,
                                                    const LidarCodecConfig& cfg,
                                                    LidarCodecStats* stats) {
  const std::size_t n = scan.cloud.size();
  const auto sized = [n](std::size_t s, const char* what) -> Status {
    if (s != 0 && s != n) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("Lidar codec: {} {} values for {} points", s, what, n));
    }
    return {};
  };
  TELEMESH_RETURN_IF_ERROR(sized(scan.intensity.size(), "intensity"));
  TELEMESH_RETURN_IF_ERROR(sized(scan.ring.size(), "ring"));
  TELEMESH_RETURN_IF_ERROR(sized(scan.azimuth_deg.size(), "azimuth"));
  TELEMESH_RETURN_IF_ERROR(sized(scan.time_s.size(), "time"));
  TELEMESH_RETURN_IF_ERROR(sized(scan.cloud.labels.size(), "label"));
  if (n > kMaxPoints) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("Lidar codec: {} points (limit {})", n, kMaxPoints));
  }
  if (!(cfg.range_step_m > 0) || !std::isfinite(cfg.range_step_m) || !(cfg.time_step_s > 0) ||
      !std::isfinite(cfg.time_step_s) || cfg.azimuth_bins < 1 || cfg.azimuth_bins > 65535 ||
      !(cfg.angle_step_deg >= 1e-6 && cfg.angle_step_deg <= 0.065)) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("Lidar codec: settings out of range (range step {} m, time step "
                    "{} s, {} azimuth bins, angle step {} degrees, 1e-6 to 0.065)",
                    cfg.range_step_m, cfg.time_step_s, cfg.azimuth_bins, cfg.angle_step_deg));
  }
  std::uint8_t flags = 0;
  if (!scan.intensity.empty()) {
    flags |= kIntensity;
    const bool u8 = std::all_of(scan.intensity.begin(), scan.intensity.end(),
                                [](float v) { return v >= 0 && v <= 255 && std::round(v) == v; });
    if (u8) flags |= kIntensityU8;
  }
  if (!scan.ring.empty()) flags |= kRing;
  if (!scan.azimuth_deg.empty()) flags |= kAzimuth;
  if (!scan.time_s.empty()) flags |= kTime;
  if (!scan.cloud.labels.empty()) flags |= kLabels;

  int rings = 0;
  for (std::uint8_t r : scan.ring) rings = std::max(rings, r + 1);
  const int bins = cfg.azimuth_bins;
  if (static_cast<std::uint64_t>(rings) * static_cast<std::uint64_t>(bins) > kMaxCells) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("Lidar codec: {} rings x {} bins is more than {} cells", rings,
                                 bins, kMaxCells));
  }
  // Each ring's elevation: the median over its points.
  std::vector<float> elevation(static_cast<std::size_t>(rings), 0.0f);
  {
    std::vector<std::vector<float>> el(static_cast<std::size_t>(rings));
    for (std::size_t i = 0; i < scan.ring.size(); ++i) {
      const Eigen::Vector3d p = scan.cloud.positions[i].cast<double>();
      const double r = p.norm();
      if (!std::isfinite(r) || r <= 0) continue;
      el[scan.ring[i]].push_back(static_cast<float>(std::asin(p.z() / r) / kDeg));
    }
    for (std::size_t r = 0; r < el.size(); ++r) {
      if (el[r].empty()) continue;
      auto mid = el[r].begin() + static_cast<std::ptrdiff_t>(el[r].size() / 2);
      std::nth_element(el[r].begin(), mid, el[r].end());
      elevation[r] = *mid;
    }
  }
  // Place points in the image; the rest are exceptions.
  const std::size_t cells = static_cast<std::size_t>(rings) * static_cast<std::size_t>(bins);
  std::vector<std::int32_t> cell_point(cells, -1);
  std::vector<std::int64_t> col_az(static_cast<std::size_t>(bins), -1);
  std::vector<std::int64_t> q(cells, 0);
  std::vector<std::uint32_t> exceptions;
  const auto angle_units = static_cast<std::uint16_t>(std::lround(cfg.angle_step_deg * 1e6));
  const double angle_step = angle_units * 1e-6;
  std::vector<std::int64_t> d_az(cells, 0), d_el(cells, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = scan.cloud.positions[i].cast<double>();
    const double r = p.norm();
    if (scan.ring.empty() || !std::isfinite(r) || r <= 0) {
      exceptions.push_back(static_cast<std::uint32_t>(i));
      continue;
    }
    double az = scan.azimuth_deg.empty() ? std::atan2(p.y(), p.x()) / kDeg : scan.azimuth_deg[i];
    if (!std::isfinite(az)) {
      exceptions.push_back(static_cast<std::uint32_t>(i));
      continue;
    }
    az = std::fmod(az, 360.0);
    if (az < 0) az += 360.0;
    const auto bin = static_cast<std::size_t>(std::llround(az * bins / 360.0) % bins);
    const std::size_t cell = bin * static_cast<std::size_t>(rings) + scan.ring[i];
    const double steps = std::round(r / cfg.range_step_m);
    // Times beyond 2^40 steps (31 hours at 0.1 us) stay exceptions, so no difference overflows.
    const bool time_ok = scan.time_s.empty() || (std::isfinite(scan.time_s[i]) &&
                                                 std::abs(scan.time_s[i] / cfg.time_step_s) < 1e12);
    if (cell_point[cell] >= 0 || steps > 2147483647.0 || !time_ok) {
      exceptions.push_back(static_cast<std::uint32_t>(i));
      continue;
    }
    const std::int64_t A = col_az[bin] >= 0 ? col_az[bin] : std::llround(az * 1e4) % kAzUnits;
    // The point's own direction as residuals from the bin's azimuth and the ring's elevation.
    double daz = std::atan2(p.y(), p.x()) / kDeg - static_cast<double>(A) * 1e-4;
    daz -= 360.0 * std::round(daz / 360.0);
    const double del = std::asin(std::clamp(p.z() / r, -1.0, 1.0)) / kDeg - elevation[scan.ring[i]];
    d_az[cell] = std::llround(daz / angle_step);
    d_el[cell] = std::llround(del / angle_step);
    col_az[bin] = A;
    cell_point[cell] = static_cast<std::int32_t>(i);
    q[cell] = static_cast<std::int64_t>(steps);
  }
  const std::size_t image_points = n - exceptions.size();

  // Channels.
  std::vector<std::uint8_t> occupancy((cells + 7) / 8, 0), col_ch, range_ch, daz_ch, del_ch,
      tbase_ch, toff_ch, inten_ch, label_ch, exc_ch;
  std::vector<std::int64_t> last_daz(static_cast<std::size_t>(rings), 0),
      last_del(static_cast<std::size_t>(rings), 0);
  RangePredictor pred(rings);
  std::vector<std::int64_t> last_off(static_cast<std::size_t>(rings), 0);
  std::int64_t prev_base = 0, prev_base_delta = 0;
  const auto T = [&](std::size_t i) -> std::int64_t {
    return std::llround(scan.time_s[i] / cfg.time_step_s);
  };
  for (std::size_t b = 0; b < static_cast<std::size_t>(bins); ++b) {
    if (col_az[b] < 0) continue;
    const std::int64_t nominal = static_cast<std::int64_t>(b) * kAzUnits / bins;
    PutVarint(col_ch, ZigZag(col_az[b] - nominal));
    std::int64_t base = 0;
    if (flags & kTime) {
      bool first = true;
      for (int r = 0; r < rings; ++r) {
        const std::int32_t i =
            cell_point[b * static_cast<std::size_t>(rings) + static_cast<std::size_t>(r)];
        if (i < 0) continue;
        base =
            first ? T(static_cast<std::size_t>(i)) : std::min(base, T(static_cast<std::size_t>(i)));
        first = false;
      }
      const std::int64_t delta = base - prev_base;
      PutVarint(tbase_ch, ZigZag(delta - prev_base_delta));
      prev_base_delta = delta;
      prev_base = base;
    }
    std::int64_t below = -1;
    for (int r = 0; r < rings; ++r) {
      const std::size_t cell = b * static_cast<std::size_t>(rings) + static_cast<std::size_t>(r);
      const std::int32_t i = cell_point[cell];
      if (i < 0) {
        below = -1;
        continue;
      }
      const auto pi = static_cast<std::size_t>(i);
      occupancy[cell / 8] = static_cast<std::uint8_t>(occupancy[cell / 8] | (1u << (cell % 8)));
      PutVarint(range_ch, ZigZag(q[cell] - pred.Predict(r, below)));
      pred.Update(r, q[cell], below);
      below = q[cell];
      PutVarint(daz_ch, ZigZag(d_az[cell] - last_daz[static_cast<std::size_t>(r)]));
      PutVarint(del_ch, ZigZag(d_el[cell] - last_del[static_cast<std::size_t>(r)]));
      last_daz[static_cast<std::size_t>(r)] = d_az[cell];
      last_del[static_cast<std::size_t>(r)] = d_el[cell];
      if (flags & kTime) {
        const std::int64_t off = T(pi) - base;
        PutVarint(toff_ch, ZigZag(off - last_off[static_cast<std::size_t>(r)]));
        last_off[static_cast<std::size_t>(r)] = off;
      }
      if (flags & kIntensityU8)
        inten_ch.push_back(static_cast<std::uint8_t>(scan.intensity[pi]));
      else if (flags & kIntensity)
        Put<float>(inten_ch, scan.intensity[pi]);
      if (flags & kLabels) label_ch.push_back(scan.cloud.labels[pi]);
    }
  }
  for (std::uint32_t i : exceptions) {
    const Eigen::Vector3f& p = scan.cloud.positions[i];
    Put<float>(exc_ch, p.x());
    Put<float>(exc_ch, p.y());
    Put<float>(exc_ch, p.z());
    if (flags & kRing) exc_ch.push_back(scan.ring[i]);
    if (flags & kAzimuth) Put<float>(exc_ch, scan.azimuth_deg[i]);
    if (flags & kIntensity) Put<float>(exc_ch, scan.intensity[i]);
    if (flags & kTime) Put<float>(exc_ch, scan.time_s[i]);
    if (flags & kLabels) exc_ch.push_back(scan.cloud.labels[i]);
  }

  std::vector<std::uint8_t> out(kCodecMagic, kCodecMagic + 4);
  out.push_back(kVersion);
  out.push_back(flags);
  Put<std::uint16_t>(out, static_cast<std::uint16_t>(rings));
  Put<std::uint16_t>(out, static_cast<std::uint16_t>(bins));
  Put<std::uint16_t>(out, angle_units);
  Put<double>(out, cfg.range_step_m);
  Put<double>(out, cfg.time_step_s);
  Put<std::uint32_t>(out, static_cast<std::uint32_t>(image_points));
  Put<std::uint32_t>(out, static_cast<std::uint32_t>(exceptions.size()));
  std::vector<std::uint8_t> el_ch;
  for (float e : elevation) Put<float>(el_ch, e);
  for (const auto* ch : {&el_ch, &occupancy, &col_ch, &range_ch, &daz_ch, &del_ch, &tbase_ch,
                         &toff_ch, &inten_ch, &label_ch, &exc_ch}) {
    TELEMESH_RETURN_IF_ERROR(PutChannel(out, *ch, cfg.zstd_level));
  }
  if (stats != nullptr) *stats = {image_points, exceptions.size(), out.size()};
  return out;
}

Expected<io::LidarScan> DecodeLidarScan(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < kHeaderBytes || std::memcmp(bytes.data(), kCodecMagic, 4) != 0) {
    return MakeError(
        ErrorCode::kCorrupt,
        fmt::format("Lidar codec: {} bytes do not start with a TMLC header", bytes.size()));
  }
  ChannelReader rd(bytes.subspan(4));
  TELEMESH_ASSIGN_OR_RETURN(std::uint8_t version, rd.Get<std::uint8_t>("version"));
  if (version != kVersion) {
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("Lidar codec: version {} (this build reads {})", version, kVersion));
  }
  TELEMESH_ASSIGN_OR_RETURN(std::uint8_t flags, rd.Get<std::uint8_t>("flags"));
  TELEMESH_ASSIGN_OR_RETURN(std::uint16_t rings16, rd.Get<std::uint16_t>("rings"));
  TELEMESH_ASSIGN_OR_RETURN(std::uint16_t bins16, rd.Get<std::uint16_t>("bins"));
  TELEMESH_ASSIGN_OR_RETURN(std::uint16_t reserved, rd.Get<std::uint16_t>("angle step"));
  TELEMESH_ASSIGN_OR_RETURN(double range_step, rd.Get<double>("range step"));
  TELEMESH_ASSIGN_OR_RETURN(double time_step, rd.Get<double>("time step"));
  TELEMESH_ASSIGN_OR_RETURN(std::uint32_t image_points, rd.Get<std::uint32_t>("image points"));
  TELEMESH_ASSIGN_OR_RETURN(std::uint32_t n_exc, rd.Get<std::uint32_t>("exceptions"));
  const auto bad = [](std::string what) {
    return MakeError(ErrorCode::kCorrupt, "Lidar codec: " + what);
  };
  if (flags & ~0x3F) return bad(fmt::format("flags 0x{:02X} has unknown bits", flags));
  if ((flags & kIntensityU8) && !(flags & kIntensity))
    return bad("flags: u8 intensity without intensity");
  if (reserved == 0) return bad("angle step is 0");
  const double angle_step = reserved * 1e-6;
  const int rings = rings16, bins = bins16;
  if (rings > 256) return bad(fmt::format("rings {} is more than 256", rings));
  if (bins < 1) return bad("bins is 0");
  if (!(range_step > 0) || !std::isfinite(range_step))
    return bad(fmt::format("range step {} is not positive", range_step));
  if (!(time_step > 0) || !std::isfinite(time_step))
    return bad(fmt::format("time step {} is not positive", time_step));
  if (static_cast<std::uint64_t>(image_points) + n_exc > kMaxPoints) {
    return bad(fmt::format("{} + {} points is more than {}", image_points, n_exc, kMaxPoints));
  }
  if (!(flags & kRing) && image_points > 0)
    return bad(fmt::format("{} image points without rings", image_points));
  const std::size_t cells = static_cast<std::size_t>(rings) * static_cast<std::size_t>(bins);
  if (image_points > cells)
    return bad(fmt::format("{} image points in {} cells", image_points, cells));
  const std::size_t np = image_points;
  TELEMESH_ASSIGN_OR_RETURN(auto el_ch, rd.Channel("elevations", std::size_t(rings) * 4, true));
  TELEMESH_ASSIGN_OR_RETURN(auto occ, rd.Channel("occupancy", (cells + 7) / 8, true));
  TELEMESH_ASSIGN_OR_RETURN(auto col_ch,
                            rd.Channel("column azimuths", std::size_t(bins) * 10, false));
  TELEMESH_ASSIGN_OR_RETURN(auto range_ch, rd.Channel("ranges", np * 10, false));
  TELEMESH_ASSIGN_OR_RETURN(auto daz_ch, rd.Channel("azimuth residuals", np * 10, false));
  TELEMESH_ASSIGN_OR_RETURN(auto del_ch, rd.Channel("elevation residuals", np * 10, false));
  TELEMESH_ASSIGN_OR_RETURN(
      auto tbase_ch, rd.Channel("time bases", (flags & kTime) ? std::size_t(bins) * 10 : 0, false));
  TELEMESH_ASSIGN_OR_RETURN(auto toff_ch,
                            rd.Channel("time offsets", (flags & kTime) ? np * 10 : 0, false));
  const std::size_t inten_bytes = (flags & kIntensityU8) ? np : (flags & kIntensity) ? np * 4 : 0;
  TELEMESH_ASSIGN_OR_RETURN(auto inten_ch, rd.Channel("intensity", inten_bytes, true));
  TELEMESH_ASSIGN_OR_RETURN(auto label_ch, rd.Channel("labels", (flags & kLabels) ? np : 0, true));
  const std::size_t stride = 12 + ((flags & kRing) ? 1 : 0) + ((flags & kAzimuth) ? 4 : 0) +
                             ((flags & kIntensity) ? 4 : 0) + ((flags & kTime) ? 4 : 0) +
                             ((flags & kLabels) ? 1 : 0);
  TELEMESH_ASSIGN_OR_RETURN(auto exc_ch,
                            rd.Channel("exceptions", std::size_t(n_exc) * stride, true));
  if (rd.pos() + 4 != bytes.size()) {
    return bad(fmt::format("{} bytes after the last channel", bytes.size() - rd.pos() - 4));
  }
  std::size_t occupied = 0;
  for (std::uint8_t b : occ) occupied += static_cast<std::size_t>(std::popcount(b));
  if (occupied != np)
    return bad(fmt::format("occupancy has {} cells, header says {} image points", occupied, np));
  std::vector<float> elevation(static_cast<std::size_t>(rings));
  for (std::size_t r = 0; r < elevation.size(); ++r) {
    std::memcpy(&elevation[r], el_ch.data() + 4 * r, 4);
    if (!std::isfinite(elevation[r]) || std::abs(elevation[r]) > 90.0f)
      return bad(fmt::format("ring {} elevation {} is not in -90..90 degrees", r, elevation[r]));
  }

  io::LidarScan s;
  const std::size_t n = np + n_exc;
  s.cloud.positions.reserve(n);
  if (flags & kRing) s.ring.reserve(n);
  if (flags & kAzimuth) s.azimuth_deg.reserve(n);
  if (flags & kIntensity) s.intensity.reserve(n);
  if (flags & kTime) s.time_s.reserve(n);
  if (flags & kLabels) s.cloud.labels.reserve(n);
  VarintReader col(col_ch, "column azimuths"), rng(range_ch, "ranges"), tb(tbase_ch, "time bases"),
      to(toff_ch, "time offsets"), rda(daz_ch, "azimuth residuals"),
      rde(del_ch, "elevation residuals");
  std::vector<std::int64_t> last_daz(static_cast<std::size_t>(rings), 0),
      last_del(static_cast<std::size_t>(rings), 0);
  RangePredictor pred(rings);
  std::vector<std::int64_t> last_off(static_cast<std::size_t>(rings), 0);
  std::int64_t prev_base = 0, prev_base_delta = 0;
  std::size_t k = 0;  // image point index
  for (std::size_t b = 0; b < static_cast<std::size_t>(bins); ++b) {
    bool any = false;
    for (int r = 0; r < rings && !any; ++r) {
      const std::size_t cell = b * static_cast<std::size_t>(rings) + static_cast<std::size_t>(r);
      any = (occ[cell / 8] >> (cell % 8)) & 1;
    }
    if (!any) continue;
    TELEMESH_ASSIGN_OR_RETURN(std::int64_t da, col.Next());
    const std::int64_t A = WrapAdd(static_cast<std::int64_t>(b) * kAzUnits / bins, da);
    if (A < 0 || A >= kAzUnits)
      return bad(fmt::format("bin {} azimuth {} is not in 0..360 degrees", b,
                             static_cast<double>(A) * 1e-4));
    const double az = static_cast<double>(A) * 1e-4;
    std::int64_t base = 0;
    if (flags & kTime) {
      TELEMESH_ASSIGN_OR_RETURN(std::int64_t dd, tb.Next());
      const std::int64_t delta = WrapAdd(prev_base_delta, dd);
      base = WrapAdd(prev_base, delta);
      prev_base_delta = delta;
      prev_base = base;
    }
    std::int64_t below = -1;
    for (int r = 0; r < rings; ++r) {
      const std::size_t cell = b * static_cast<std::size_t>(rings) + static_cast<std::size_t>(r);
      if (!((occ[cell / 8] >> (cell % 8)) & 1)) {
        below = -1;
        continue;
      }
      TELEMESH_ASSIGN_OR_RETURN(std::int64_t res, rng.Next());
      const std::int64_t qv = WrapAdd(pred.Predict(r, below), res);
      if (qv < 0 || qv > 2147483647)
        return bad(fmt::format("bin {} ring {}: range {} steps is out of range", b, r, qv));
      pred.Update(r, qv, below);
      below = qv;
      TELEMESH_ASSIGN_OR_RETURN(std::int64_t ea, rda.Next());
      TELEMESH_ASSIGN_OR_RETURN(std::int64_t ee, rde.Next());
      const std::int64_t da_r = WrapAdd(last_daz[static_cast<std::size_t>(r)], ea);
      const std::int64_t de_r = WrapAdd(last_del[static_cast<std::size_t>(r)], ee);
      last_daz[static_cast<std::size_t>(r)] = da_r;
      last_del[static_cast<std::size_t>(r)] = de_r;
      const Eigen::Vector3d p =
          Ray(az + static_cast<double>(da_r) * angle_step,
              elevation[static_cast<std::size_t>(r)] + static_cast<double>(de_r) * angle_step) *
          (static_cast<double>(qv) * range_step);
      s.cloud.positions.push_back(p.cast<float>());
      s.ring.push_back(static_cast<std::uint8_t>(r));
      if (flags & kAzimuth) s.azimuth_deg.push_back(static_cast<float>(az));
      if (flags & kTime) {
        TELEMESH_ASSIGN_OR_RETURN(std::int64_t d, to.Next());
        const std::int64_t off = WrapAdd(last_off[static_cast<std::size_t>(r)], d);
        last_off[static_cast<std::size_t>(r)] = off;
        s.time_s.push_back(static_cast<float>(static_cast<double>(WrapAdd(base, off)) * time_step));
      }
      if (flags & kIntensityU8) {
        s.intensity.push_back(inten_ch[k]);
      } else if (flags & kIntensity) {
        float v;
        std::memcpy(&v, inten_ch.data() + 4 * k, 4);
        s.intensity.push_back(v);
      }
      if (flags & kLabels) s.cloud.labels.push_back(label_ch[k]);
      ++k;
    }
  }
  const std::uint8_t* e = exc_ch.data();
  const auto f32 = [&e] {
    float v;
    std::memcpy(&v, e, 4);
    e += 4;
    return v;
  };
  for (std::size_t i = 0; i < n_exc; ++i) {
    const float x = f32(), y = f32(), z = f32();
    s.cloud.positions.emplace_back(x, y, z);
    if (flags & kRing) s.ring.push_back(*e++);
    if (flags & kAzimuth) s.azimuth_deg.push_back(f32());
    if (flags & kIntensity) s.intensity.push_back(f32());
    if (flags & kTime) s.time_s.push_back(f32());
    if (flags & kLabels) s.cloud.labels.push_back(*e++);
  }
  return s;
}

}  // namespace telemesh::fleet
