#include "telemesh/io/velodyne.hpp"

#include <pcap/pcap.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>

#include <fmt/format.h>

namespace telemesh::io {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr std::uint16_t kBlockFlag = 0xEEFF;  // upper bank; the HDL-32E uses it for every block
constexpr std::size_t kBlockBytes = 100;      // flag, azimuth, 32 x (distance, intensity)
constexpr double kHourUs = 3600e6;
// Largest revolution the encoder accepts: 2^20 firing blocks, about 48 s of firing.
constexpr std::int64_t kMaxBlocks = std::int64_t{1} << 20;

// HDL-32E user manual, vertical angle by laser id: even ids from -30.67 upwards, odd ids from -9.33
// upwards, 1.33 degrees apart.
constexpr std::array<float, kHdl32Lasers> kElevationsDeg = {
    -30.67f, -9.33f, -29.33f, -8.00f, -28.00f, -6.67f, -26.67f, -5.33f,
    -25.33f, -4.00f, -24.00f, -2.67f, -22.67f, -1.33f, -21.33f, 0.00f,
    -20.00f, 1.33f,  -18.67f, 2.67f,  -17.33f, 4.00f,  -16.00f, 5.33f,
    -14.67f, 6.67f,  -13.33f, 8.00f,  -12.00f, 9.33f,  -10.67f, 10.67f};

std::uint16_t Get16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));  // little-endian, as the sensor sends
}
std::uint16_t Get16Be(const std::uint8_t* p) {
  return static_cast<std::uint16_t>((p[0] << 8) | p[1]);  // network order
}
void Put16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v & 0xFF);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
void Put16Be(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v >> 8);
  p[1] = static_cast<std::uint8_t>(v & 0xFF);
}

// Packet azimuth (0.01 degree clockwise) <-> LidarScan azimuth (degrees counter-clockwise).
float CcwDeg(std::uint16_t azimuth) {
  return static_cast<float>((36000 - azimuth) % 36000) / 100.0f;
}
std::uint16_t PacketAzimuth(double ccw_deg) {
  double a = std::fmod(ccw_deg, 360.0);
  if (a < 0) a += 360.0;
  const auto cw = static_cast<long>(std::lround((360.0 - a) * 100.0)) % 36000;
  return static_cast<std::uint16_t>(cw);
}

void AppendBlock(const Hdl32Packet& packet, int b, double t_ref_us, LidarScan& out) {
  const Hdl32Block& block = packet.blocks[static_cast<std::size_t>(b)];
  const float az = CcwDeg(block.azimuth);
  const double ca = std::cos(az * kDegToRad), sa = std::sin(az * kDegToRad);
  double t0 = static_cast<double>(packet.timestamp_us) + b * kHdl32CycleS * 1e6 - t_ref_us;
  if (t0 < -kHourUs / 2) t0 += kHourUs;  // the hour rolled over inside the revolution
  for (int laser = 0; laser < kHdl32Lasers; ++laser) {
    const std::uint16_t d = block.distance[static_cast<std::size_t>(laser)];
    if (d == 0) continue;
    const double r = d * kHdl32RangeStepM;
    const double el = kElevationsDeg[static_cast<std::size_t>(laser)] * kDegToRad;
    const double ce = std::cos(el);
    out.cloud.positions.emplace_back(static_cast<float>(r * ce * ca),
                                     static_cast<float>(r * ce * sa),
                                     static_cast<float>(r * std::sin(el)));
    out.intensity.push_back(block.intensity[static_cast<std::size_t>(laser)]);
    out.ring.push_back(static_cast<std::uint8_t>(Hdl32RingOfLaser(laser)));
    out.azimuth_deg.push_back(az);
    out.time_s.push_back(static_cast<float>((t0 + laser * kHdl32LaserGapS * 1e6) * 1e-6));
  }
}

}  // namespace

const std::array<float, kHdl32Lasers>& Hdl32LaserElevationsDeg() { return kElevationsDeg; }

int Hdl32RingOfLaser(int laser) { return laser % 2 == 0 ? laser / 2 : 16 + laser / 2; }
int Hdl32LaserOfRing(int ring) { return ring < 16 ? 2 * ring : 2 * (ring - 16) + 1; }

Expected<Hdl32Packet> ParseHdl32Packet(std::span<const std::uint8_t> payload) {
  if (payload.size() != kHdl32PacketBytes) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("HDL-32E packet: payload is {} bytes, a data packet has {}",
                                 payload.size(), kHdl32PacketBytes));
  }
  Hdl32Packet p;
  const std::uint8_t* d = payload.data();
  for (int b = 0; b < kHdl32Blocks; ++b) {
    const std::uint8_t* q = d + static_cast<std::size_t>(b) * kBlockBytes;
    const std::uint16_t flag = Get16(q);
    if (flag != kBlockFlag) {
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("HDL-32E packet: block {} flag 0x{:04X} is not 0xEEFF", b, flag));
    }
    Hdl32Block& block = p.blocks[static_cast<std::size_t>(b)];
    block.azimuth = Get16(q + 2);
    if (block.azimuth >= 36000) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("HDL-32E packet: block {} azimuth {} is not below 36000 (0.01 "
                                   "degree units)",
                                   b, block.azimuth));
    }
    for (int l = 0; l < kHdl32Lasers; ++l) {
      block.distance[static_cast<std::size_t>(l)] = Get16(q + 4 + 3 * l);
      block.intensity[static_cast<std::size_t>(l)] = q[4 + 3 * l + 2];
    }
  }
  const std::uint8_t* tail = d + kHdl32Blocks * kBlockBytes;
  std::memcpy(&p.timestamp_us, tail, 4);  // little-endian host, as everywhere in telemesh
  if (p.timestamp_us >= 3600u * 1000000u) {
    return MakeError(
        ErrorCode::kCorrupt,
        fmt::format("HDL-32E packet: timestamp {} us is not within the hour", p.timestamp_us));
  }
  p.return_mode = tail[4];
  p.product = tail[5];
  return p;
}

void SerializeHdl32Packet(const Hdl32Packet& p, std::span<std::uint8_t, kHdl32PacketBytes> out) {
  std::uint8_t* d = out.data();
  for (int b = 0; b < kHdl32Blocks; ++b) {
    std::uint8_t* q = d + static_cast<std::size_t>(b) * kBlockBytes;
    const Hdl32Block& block = p.blocks[static_cast<std::size_t>(b)];
    Put16(q, kBlockFlag);
    Put16(q + 2, block.azimuth);
    for (int l = 0; l < kHdl32Lasers; ++l) {
      Put16(q + 4 + 3 * l, block.distance[static_cast<std::size_t>(l)]);
      q[4 + 3 * l + 2] = block.intensity[static_cast<std::size_t>(l)];
    }
  }
  std::uint8_t* tail = d + kHdl32Blocks * kBlockBytes;
  std::memcpy(tail, &p.timestamp_us, 4);
  tail[4] = p.return_mode;
  tail[5] = p.product;
}

void AppendHdl32Points(const Hdl32Packet& packet, double t_ref_us, LidarScan& out) {
  for (int b = 0; b < kHdl32Blocks; ++b) AppendBlock(packet, b, t_ref_us, out);
}

Expected<std::vector<std::uint8_t>> EncodeHdl32Packets(const LidarScan& scan, double t_start_s,
                                                       Hdl32EncodeStats* stats) {
  const std::size_t n = scan.cloud.size();
  const auto need = [n](std::size_t size, const char* what) -> Status {
    if (size != n) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("HDL-32E packets: {} {} values for {} points (needed per point)",
                                   size, what, n));
    }
    return {};
  };
  TELEMESH_RETURN_IF_ERROR(need(scan.ring.size(), "ring"));
  TELEMESH_RETURN_IF_ERROR(need(scan.azimuth_deg.size(), "azimuth"));
  TELEMESH_RETURN_IF_ERROR(need(scan.time_s.size(), "time_s"));
  if (!scan.intensity.empty()) TELEMESH_RETURN_IF_ERROR(need(scan.intensity.size(), "intensity"));
  if (!std::isfinite(t_start_s)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("HDL-32E packets: start time {} is not finite", t_start_s));
  }
  Hdl32EncodeStats st;
  struct Slot {
    bool used = false;
    std::uint16_t azimuth = 0;
  };
  std::vector<Slot> slots;
  std::vector<Hdl32Block> blocks;
  for (std::size_t i = 0; i < n; ++i) {
    const int ring = scan.ring[i];
    if (ring >= kHdl32Lasers) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("HDL-32E packets: point {}: ring {} is not 0-31", i, ring));
    }
    const float az = scan.azimuth_deg[i], t = scan.time_s[i];
    if (!std::isfinite(az) || !std::isfinite(t)) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("HDL-32E packets: point {}: azimuth {} or time {} is not finite", i, az, t));
    }
    const int laser = Hdl32LaserOfRing(ring);
    const double kf = (t - laser * kHdl32LaserGapS) / kHdl32CycleS;
    if (kf < -0.5 || kf >= static_cast<double>(kMaxBlocks)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("HDL-32E packets: point {}: time {} s is outside the revolution "
                                   "(0 to {:.1f} s)",
                                   i, t, static_cast<double>(kMaxBlocks) * kHdl32CycleS));
    }
    const auto k = static_cast<std::size_t>(std::llround(std::max(0.0, kf)));
    const double r = scan.cloud.positions[i].cast<double>().norm();
    const double steps = std::round(r / kHdl32RangeStepM);
    if (!std::isfinite(r) || steps > 65535.0) {
      ++st.beyond_range;
      continue;
    }
    if (k >= blocks.size()) {
      blocks.resize(k + 1);
      slots.resize(k + 1);
    }
    Hdl32Block& block = blocks[k];
    auto& dist = block.distance[static_cast<std::size_t>(laser)];
    if (dist != 0) {
      ++st.duplicates;
      continue;
    }
    if (!slots[k].used) {
      slots[k].used = true;
      slots[k].azimuth = PacketAzimuth(az);
      block.azimuth = slots[k].azimuth;
    }
    dist = static_cast<std::uint16_t>(std::max(1.0, steps));
    const float in = scan.intensity.empty() ? 0.0f : scan.intensity[i];
    block.intensity[static_cast<std::size_t>(laser)] = static_cast<std::uint8_t>(
        std::clamp(std::round(std::isfinite(in) ? in : 0.0f), 0.0f, 255.0f));
    ++st.points;
  }
  // Empty blocks get an azimuth between their neighbours (the sensor keeps turning); before the
  // first and after the last return they repeat the nearest one, which never reads as a wrap.
  const std::size_t used_blocks = blocks.size();
  const std::size_t packets = (used_blocks + kHdl32Blocks - 1) / kHdl32Blocks;
  blocks.resize(packets * kHdl32Blocks);
  slots.resize(blocks.size());
  std::size_t prev = blocks.size();
  for (std::size_t k = 0; k < blocks.size(); ++k) {
    if (!slots[k].used) continue;
    if (prev == blocks.size()) {
      for (std::size_t j = 0; j < k; ++j) blocks[j].azimuth = slots[k].azimuth;
    } else if (k > prev + 1) {
      int delta = static_cast<int>(slots[k].azimuth) - static_cast<int>(slots[prev].azimuth);
      if (delta > 18000) delta -= 36000;
      if (delta < -18000) delta += 36000;
      for (std::size_t j = prev + 1; j < k; ++j) {
        const double f = static_cast<double>(j - prev) / static_cast<double>(k - prev);
        long a = slots[prev].azimuth + std::lround(f * delta);
        a = ((a % 36000) + 36000) % 36000;
        blocks[j].azimuth = static_cast<std::uint16_t>(a);
      }
    }
    prev = k;
  }
  if (prev != blocks.size())
    for (std::size_t j = prev + 1; j < blocks.size(); ++j) blocks[j].azimuth = slots[prev].azimuth;

  std::vector<std::uint8_t> out(packets * kHdl32PacketBytes);
  const double start_us = std::fmod(t_start_s * 1e6, kHourUs);
  for (std::size_t j = 0; j < packets; ++j) {
    Hdl32Packet p;
    std::copy_n(blocks.begin() + static_cast<std::ptrdiff_t>(j * kHdl32Blocks), kHdl32Blocks,
                p.blocks.begin());
    double ts =
        std::fmod(start_us + static_cast<double>(j * kHdl32Blocks) * kHdl32CycleS * 1e6, kHourUs);
    if (ts < 0) ts += kHourUs;
    p.timestamp_us = static_cast<std::uint32_t>(std::llround(ts)) % (3600u * 1000000u);
    SerializeHdl32Packet(p, std::span<std::uint8_t, kHdl32PacketBytes>(
                                out.data() + j * kHdl32PacketBytes, kHdl32PacketBytes));
  }
  if (stats != nullptr) *stats = st;
  return out;
}

// ------------------------------------------------------------------------------------------------
// pcap reader

struct Hdl32PcapReader::Impl {
  pcap_t* pcap = nullptr;
  std::string name;
  Hdl32PcapOptions options;
  std::int64_t packets = 0, skipped = 0;
  Hdl32Packet packet;
  int block = kHdl32Blocks;  // next block of `packet` to use; kHdl32Blocks: read a packet
  bool have_prev = false;
  std::uint16_t prev_azimuth = 0;
  int direction = 0;  // +1 clockwise (a real sensor), -1 counter-clockwise, 0 not known yet
  double scan_start_us = 0;

  ~Impl() {
    if (pcap != nullptr) pcap_close(pcap);
  }

  Error Fail(std::int64_t index, const std::string& what) const {
    return Error{ErrorCode::kCorrupt, fmt::format("{}: packet {}: {}", name, index, what)};
  }

  Status Start(pcap_t* p) {
    pcap = p;
    if (pcap_datalink(pcap) != DLT_EN10MB) {
      return MakeError(
          ErrorCode::kUnsupported,
          fmt::format("{}: pcap link type {} is not Ethernet (1)", name, pcap_datalink(pcap)));
    }
    return {};
  }

  // Reads pcap records until an HDL-32E data packet; false at the end.
  Expected<bool> ReadPacket() {
    for (;;) {
      pcap_pkthdr* h = nullptr;
      const u_char* data = nullptr;
      const int rc = pcap_next_ex(pcap, &h, &data);
      if (rc == PCAP_ERROR_BREAK) return false;
      const std::int64_t index = packets;
      if (rc != 1) {
        return Unexpected(Fail(
            index, fmt::format("unreadable record (truncated capture?): {}", pcap_geterr(pcap))));
      }
      ++packets;
      const std::size_t cap = h->caplen;
      const auto skip = [&] { ++skipped; };
      if (cap < 14) {
        skip();
        continue;
      }
      std::size_t off = 12;
      std::uint16_t type = Get16Be(data + off);
      if (type == 0x8100) {  // 802.1Q VLAN tag
        if (cap < 18) {
          skip();
          continue;
        }
        off += 4;
        type = Get16Be(data + off);
      }
      off += 2;
      if (type != 0x0800 || cap < off + 20 || (data[off] >> 4) != 4) {
        skip();
        continue;
      }
      const std::size_t ihl = static_cast<std::size_t>(data[off] & 0x0F) * 4;
      const std::uint16_t frag = Get16Be(data + off + 6);
      if (data[off + 9] != 17 || ihl < 20 || (frag & 0x3FFF) != 0) {
        skip();  // not UDP, or an IP fragment
        continue;
      }
      const std::size_t udp = off + ihl;
      if (cap < udp + 8) {
        skip();
        continue;
      }
      if (Get16Be(data + udp + 2) != options.port) {
        skip();
        continue;
      }
      const std::size_t udp_len = Get16Be(data + udp + 4);
      if (udp_len < 8 || udp + udp_len > cap) {
        return Unexpected(Fail(index, fmt::format("UDP length {} but {} bytes captured after the "
                                                  "UDP header's start (truncated or snapped)",
                                                  udp_len, cap - udp)));
      }
      auto p = ParseHdl32Packet({data + udp + 8, udp_len - 8});
      if (!p) return Unexpected(Fail(index, p.error().message));
      packet = *p;
      block = 0;
      return true;
    }
  }
};

Hdl32PcapReader::Hdl32PcapReader() : impl_(std::make_unique<Impl>()) {}
Hdl32PcapReader::~Hdl32PcapReader() = default;
Hdl32PcapReader::Hdl32PcapReader(Hdl32PcapReader&&) noexcept = default;
Hdl32PcapReader& Hdl32PcapReader::operator=(Hdl32PcapReader&&) noexcept = default;

Status Hdl32PcapReader::Open(const std::filesystem::path& path, const Hdl32PcapOptions& options) {
  impl_ = std::make_unique<Impl>();
  impl_->name = path.string();
  impl_->options = options;
  char err[PCAP_ERRBUF_SIZE] = {};
  pcap_t* p = pcap_open_offline(path.c_str(), err);
  if (p == nullptr) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: not a readable pcap file ({})", path.string(), err));
  }
  return impl_->Start(p);
}

Status Hdl32PcapReader::OpenMemory(std::span<const std::uint8_t> bytes, const std::string& name,
                                   const Hdl32PcapOptions& options) {
  impl_ = std::make_unique<Impl>();
  impl_->name = name;
  impl_->options = options;
  if (bytes.empty()) return MakeError(ErrorCode::kCorrupt, fmt::format("{}: empty pcap", name));
  std::FILE* f = fmemopen(const_cast<std::uint8_t*>(bytes.data()), bytes.size(), "rb");
  if (f == nullptr) return MakeError(ErrorCode::kIo, fmt::format("{}: fmemopen failed", name));
  char err[PCAP_ERRBUF_SIZE] = {};
  pcap_t* p = pcap_fopen_offline(f, err);  // owns f from here on
  if (p == nullptr) {
    std::fclose(f);
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not a readable pcap ({})", name, err));
  }
  return impl_->Start(p);
}

Expected<bool> Hdl32PcapReader::Next(LidarScan& out) {
  out.Clear();
  Impl& s = *impl_;
  if (s.pcap == nullptr)
    return MakeError(ErrorCode::kInvalidArgument, "HDL-32E pcap reader: not open");
  bool have = false;
  for (;;) {
    if (s.block >= kHdl32Blocks) {
      TELEMESH_ASSIGN_OR_RETURN(bool more, s.ReadPacket());
      if (!more) return have;
    }
    const Hdl32Block& b = s.packet.blocks[static_cast<std::size_t>(s.block)];
    if (s.have_prev && b.azimuth != s.prev_azimuth) {
      int delta = static_cast<int>(b.azimuth) - static_cast<int>(s.prev_azimuth);
      if (delta > 18000) delta -= 36000;
      if (delta <= -18000) delta += 36000;
      s.direction = delta > 0 ? 1 : -1;
      // A wrap: the azimuth, counted the way the sensor turns, went back.
      const bool wrap =
          s.direction > 0 ? b.azimuth < s.prev_azimuth : CcwDeg(b.azimuth) < CcwDeg(s.prev_azimuth);
      if (wrap && have) {
        s.prev_azimuth = b.azimuth;  // the block opens the next revolution; used on the next call
        s.have_prev = false;
        return true;
      }
    }
    if (!have) {
      s.scan_start_us = static_cast<double>(s.packet.timestamp_us) + s.block * kHdl32CycleS * 1e6;
      have = true;
    }
    AppendBlock(s.packet, s.block, s.scan_start_us, out);
    s.prev_azimuth = b.azimuth;
    s.have_prev = true;
    ++s.block;
  }
}

std::int64_t Hdl32PcapReader::packets() const { return impl_->packets; }
std::int64_t Hdl32PcapReader::skipped_packets() const { return impl_->skipped; }
double Hdl32PcapReader::scan_start_us() const { return impl_->scan_start_us; }

// ------------------------------------------------------------------------------------------------
// pcap writer

struct Hdl32PcapWriter::Impl {
  pcap_t* pcap = nullptr;
  pcap_dumper_t* dumper = nullptr;
  std::string name;
  Hdl32PcapOptions options;
  std::uint16_t ip_id = 0;

  Status Close() {
    Status st;
    if (dumper != nullptr) {
      if (pcap_dump_flush(dumper) != 0)
        st = MakeError(ErrorCode::kIo, fmt::format("{}: write failed", name));
      pcap_dump_close(dumper);
      dumper = nullptr;
    }
    if (pcap != nullptr) pcap_close(pcap);
    pcap = nullptr;
    return st;
  }
  ~Impl() { (void)Close(); }
};

Hdl32PcapWriter::Hdl32PcapWriter() : impl_(std::make_unique<Impl>()) {}
Hdl32PcapWriter::~Hdl32PcapWriter() = default;
Hdl32PcapWriter::Hdl32PcapWriter(Hdl32PcapWriter&&) noexcept = default;
Hdl32PcapWriter& Hdl32PcapWriter::operator=(Hdl32PcapWriter&&) noexcept = default;

Status Hdl32PcapWriter::Open(const std::filesystem::path& path, const Hdl32PcapOptions& options) {
  impl_ = std::make_unique<Impl>();
  impl_->name = path.string();
  impl_->options = options;
  impl_->pcap = pcap_open_dead(DLT_EN10MB, 65535);
  if (impl_->pcap == nullptr)
    return MakeError(ErrorCode::kInternal, fmt::format("{}: pcap_open_dead failed", path.string()));
  impl_->dumper = pcap_dump_open(impl_->pcap, path.c_str());
  if (impl_->dumper == nullptr) {
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot write ({})", path.string(), pcap_geterr(impl_->pcap)));
  }
  return {};
}

Status Hdl32PcapWriter::WriteRevolution(const LidarScan& scan, double t_start_s,
                                        Hdl32EncodeStats* stats) {
  Impl& w = *impl_;
  if (w.dumper == nullptr)
    return MakeError(ErrorCode::kInvalidArgument, "HDL-32E pcap writer: not open");
  auto payload = EncodeHdl32Packets(scan, t_start_s, stats);
  if (!payload) return Unexpected(payload.error().WithContext(w.name));
  constexpr std::size_t kEth = 14, kIp = 20, kUdp = 8;
  std::array<std::uint8_t, kEth + kIp + kUdp + kHdl32PacketBytes> frame{};
  std::uint8_t* e = frame.data();
  std::fill_n(e, 6, std::uint8_t{0xFF});                        // broadcast
  const std::uint8_t src_mac[6] = {0x60, 0x76, 0x88, 0, 0, 1};  // Velodyne's OUI
  std::memcpy(e + 6, src_mac, 6);
  Put16Be(e + 12, 0x0800);
  std::uint8_t* ip = e + kEth;
  ip[0] = 0x45;
  Put16Be(ip + 2, static_cast<std::uint16_t>(kIp + kUdp + kHdl32PacketBytes));
  Put16Be(ip + 6, 0x4000);  // don't fragment
  ip[8] = 64;
  ip[9] = 17;
  const std::uint8_t src_ip[4] = {192, 168, 1, 201}, dst_ip[4] = {255, 255, 255, 255};
  std::memcpy(ip + 12, src_ip, 4);
  std::memcpy(ip + 16, dst_ip, 4);
  std::uint8_t* udp = ip + kIp;
  Put16Be(udp, kHdl32DefaultPort);
  Put16Be(udp + 2, w.options.port);
  Put16Be(udp + 4, static_cast<std::uint16_t>(kUdp + kHdl32PacketBytes));  // checksum 0: none
  const std::size_t packets = payload->size() / kHdl32PacketBytes;
  for (std::size_t j = 0; j < packets; ++j) {
    Put16Be(ip + 4, w.ip_id++);
    Put16Be(ip + 10, 0);
    std::uint32_t sum = 0;  // RFC 791 header checksum
    for (std::size_t k = 0; k < kIp; k += 2) sum += Get16Be(ip + k);
    while (sum >> 16) sum = (sum & 0xFFFF) + (sum >> 16);
    Put16Be(ip + 10, static_cast<std::uint16_t>(~sum & 0xFFFF));
    std::memcpy(udp + kUdp, payload->data() + j * kHdl32PacketBytes, kHdl32PacketBytes);
    const double t = t_start_s + static_cast<double>(j * kHdl32Blocks) * kHdl32CycleS;
    pcap_pkthdr h{};
    const double sec = std::floor(t);
    h.ts.tv_sec = static_cast<decltype(h.ts.tv_sec)>(sec);
    h.ts.tv_usec =
        static_cast<decltype(h.ts.tv_usec)>(std::min(999999.0, std::round((t - sec) * 1e6)));
    h.caplen = h.len = static_cast<bpf_u_int32>(frame.size());
    pcap_dump(reinterpret_cast<u_char*>(w.dumper), &h, frame.data());
  }
  return {};
}

Status Hdl32PcapWriter::Close() { return impl_->Close(); }

}  // namespace telemesh::io
