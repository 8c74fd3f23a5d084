// Velodyne HDL-32E data packets (docs/formats.md, "Velodyne HDL-32E pcap"): the 1206-byte UDP
// payload, its decoding into points, revolutions assembled from a pcap capture (libpcap), and the
// writer that turns a LidarScan into packets in a pcap file.
//
// Sensor frame: x forward (packet azimuth 0), y left, z up, as the ROS velodyne driver publishes.
// The packet's azimuth turns clockwise seen from above; LidarScan::azimuth_deg is counter-clockwise
// from +x (sim/lidar.hpp), so azimuth_deg = (360 - packet azimuth) mod 360. Ring 0 is the lowest
// beam (-30.67 degrees), ring 31 the highest (+10.67).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"
#include "telemesh/io/lidar.hpp"

namespace telemesh::io {

inline constexpr std::size_t kHdl32PacketBytes = 1206;
inline constexpr int kHdl32Lasers = 32;
inline constexpr int kHdl32Blocks = 12;            // firing blocks per packet
inline constexpr double kHdl32RangeStepM = 0.002;  // distance unit
inline constexpr double kHdl32CycleS = 46.08e-6;   // one firing block (all 32 lasers)
inline constexpr double kHdl32LaserGapS = 1.152e-6;
inline constexpr std::uint16_t kHdl32DefaultPort = 2368;

// Elevation (degrees) of laser id 0..31 (the order the sensor fires them), from the HDL-32E
// manual's table; and the ring of each laser id (0 = lowest).
const std::array<float, kHdl32Lasers>& Hdl32LaserElevationsDeg();
int Hdl32RingOfLaser(int laser);
int Hdl32LaserOfRing(int ring);

struct Hdl32Block {
  std::uint16_t azimuth = 0;                           // 0.01 degree, clockwise, 0..35999
  std::array<std::uint16_t, kHdl32Lasers> distance{};  // 2 mm units, by laser id; 0 = no return
  std::array<std::uint8_t, kHdl32Lasers> intensity{};
};

struct Hdl32Packet {
  std::array<Hdl32Block, kHdl32Blocks> blocks;
  std::uint32_t timestamp_us = 0;  // first firing of block 0, microseconds past the hour
  std::uint8_t return_mode = 0x37, product = 0x21;  // factory bytes (0x37 strongest, 0x21 HDL-32E)
};

// Checks the size (1206), every block's 0xEEFF flag and azimuth (< 36000), and the timestamp
// (< 3600 s); the error names the field and value.
Expected<Hdl32Packet> ParseHdl32Packet(std::span<const std::uint8_t> payload);
void SerializeHdl32Packet(const Hdl32Packet& packet,
                          std::span<std::uint8_t, kHdl32PacketBytes> out);

// Appends the packet's returns (distance 0 left out) to `out` in firing order, with ring, azimuth,
// intensity and time_s = firing time (timestamp + block * 46.08 us + laser * 1.152 us) minus
// `t_ref_us` (microseconds past the hour), in seconds.
void AppendHdl32Points(const Hdl32Packet& packet, double t_ref_us, LidarScan& out);

struct Hdl32EncodeStats {
  std::size_t points = 0;        // written
  std::size_t beyond_range = 0;  // range above 65535 x 2 mm (131.07 m), or not finite: left out
  std::size_t duplicates = 0;    // a second return of one laser in one firing block: left out
};

// One revolution as HDL-32E packets (1206 bytes each, concatenated). Needs ring (< 32), azimuth_deg
// and time_s (from the revolution's start, as sim::CastRevolution writes them) per point. Points go
// to firing block round((time_s - laser gap) / 46.08 us); blocks without returns are written
// empty. The range is |position|, rounded to 2 mm. `t_start_s` (seconds on any clock) gives the
// timestamps. kInvalidArgument names the point and field that do not fit.
Expected<std::vector<std::uint8_t>> EncodeHdl32Packets(const LidarScan& scan, double t_start_s,
                                                       Hdl32EncodeStats* stats = nullptr);

struct Hdl32PcapOptions {
  std::uint16_t port = kHdl32DefaultPort;  // UDP destination port of the data packets
};

// Reads revolutions from a pcap capture (Ethernet, optional 802.1Q tag, IPv4, UDP). Packets that
// are not UDP to `port` (position packets, ARP, IPv6, fragments) are skipped and counted. A new
// revolution starts when the azimuth passes 0 in the direction the sensor turns.
class Hdl32PcapReader {
 public:
  Hdl32PcapReader();
  ~Hdl32PcapReader();
  Hdl32PcapReader(Hdl32PcapReader&&) noexcept;
  Hdl32PcapReader& operator=(Hdl32PcapReader&&) noexcept;

  Status Open(const std::filesystem::path& path, const Hdl32PcapOptions& options = {});
  // A pcap file in memory (read through fmemopen); `bytes` must outlive the reader. `name` is used
  // in errors.
  Status OpenMemory(std::span<const std::uint8_t> bytes, const std::string& name,
                    const Hdl32PcapOptions& options = {});
  // The next revolution (cleared first): true, or false at the end of the capture. Errors name the
  // file, the packet index (0-based, over all packets of the capture), the field and the value.
  Expected<bool> Next(LidarScan& out);

  std::int64_t packets() const;          // packets read so far
  std::int64_t skipped_packets() const;  // of which not HDL-32E data
  // Timestamp of the last revolution's first firing, microseconds past the hour.
  double scan_start_us() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Writes revolutions as Ethernet/IPv4/UDP frames from 192.168.1.201:2368 to 255.255.255.255:port
// (what the sensor sends) in a pcap file.
class Hdl32PcapWriter {
 public:
  Hdl32PcapWriter();
  ~Hdl32PcapWriter();
  Hdl32PcapWriter(Hdl32PcapWriter&&) noexcept;
  Hdl32PcapWriter& operator=(Hdl32PcapWriter&&) noexcept;

  Status Open(const std::filesystem::path& path, const Hdl32PcapOptions& options = {});
  // One revolution starting at `t_start_s` (Unix seconds for the pcap records; the packets carry
  // microseconds past the hour). See EncodeHdl32Packets.
  Status WriteRevolution(const LidarScan& scan, double t_start_s,
                         Hdl32EncodeStats* stats = nullptr);
  Status Close();  // also done by the destructor (errors then lost)

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::io
