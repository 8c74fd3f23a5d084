// Wire messages over datagrams (docs/relay.md, "UDP"): a fragmenter that splits one wire message
// into datagrams of at most `mtu` bytes, and a reassembler that puts them back together with a
// bounded number of messages in flight and a timeout. A lost fragment loses its message only:
// incomplete messages are dropped and later ones still complete. Complete messages are checked
// by ParseMessage (the wire CRC covers the reassembled bytes). No Asio here: the clang fuzz build
// compiles this.
//
// Every datagram is a 16-byte fragment header and a slice of the message, little-endian:
//   0 magic u32 "TMFG" · 4 message_id u32 · 8 index u16 · 10 count u16 · 12 total_size u32
// A message of total_size bytes in `count` fragments is cut into slices of
// chunk = ceil(total_size / count) bytes (the last one holds the rest, at least one byte; an
// empty message is one empty fragment), so the receiver checks every slice's size from the
// header alone.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "telemesh/codec/wire.hpp"
#include "telemesh/core/expected.hpp"

namespace telemesh::codec {

inline constexpr std::uint32_t kFragmentMagic = 0x4746'4D54;  // "TMFG" in little-endian bytes
inline constexpr std::size_t kFragmentHeaderSize = 16;
inline constexpr std::size_t kDefaultMtu = 1200;    // fits every path's MTU with IPv6 and tunnels
inline constexpr std::size_t kMaxDatagram = 65507;  // largest UDP payload over IPv4

struct FragmentHeader {
  std::uint32_t message_id = 0;
  std::uint16_t index = 0;
  std::uint16_t count = 1;
  std::uint32_t total_size = 0;
};

// Reads and validates the 16 header bytes of `datagram` (magic, count > 0, index < count, the
// slice's size against total_size and count); kCorrupt naming the field and value.
Expected<FragmentHeader> ParseFragmentHeader(std::span<const std::uint8_t> datagram);

// The number of fragments for a message of `message_size` bytes at `mtu`, or kInvalidArgument
// when `mtu` is outside (kFragmentHeaderSize, kMaxDatagram] or the message needs more than 65535
// fragments.
Expected<std::size_t> FragmentCount(std::size_t message_size, std::size_t mtu = kDefaultMtu);

// Writes fragment `index` of `count` (from FragmentCount) of `message` into `out`, which must hold
// at least mtu bytes; returns the datagram's size. Precondition: index < count.
std::size_t WriteFragment(std::span<const std::uint8_t> message, std::uint32_t message_id,
                          std::size_t index, std::size_t count, std::span<std::uint8_t> out);
// The 16 header bytes of that fragment and the slice of `message` it carries (for scatter/gather
// sends that do not copy the message).
void WriteFragmentHeader(const FragmentHeader& header,
                         std::span<std::uint8_t, kFragmentHeaderSize> out);
std::span<const std::uint8_t> FragmentSlice(std::span<const std::uint8_t> message,
                                            std::size_t index, std::size_t count);

// Every datagram of `message` (tests, simple senders). Errors as FragmentCount.
Expected<std::vector<std::vector<std::uint8_t>>> FragmentMessage(
    std::span<const std::uint8_t> message, std::uint32_t message_id, std::size_t mtu = kDefaultMtu);

struct ReassemblyConfig {
  std::size_t max_in_flight = 8;          // incomplete messages kept; the oldest goes first
  std::int64_t timeout_ns = 200'000'000;  // an incomplete message older than this is dropped
  WireLimits limits;                      // complete messages are parsed with these
};

// Puts fragments back into wire messages. Memory is bounded: at most max_in_flight buffers of at
// most MessageSize(limits.max_payload) bytes, whatever arrives. Not thread-safe.
class Reassembler {
 public:
  explicit Reassembler(ReassemblyConfig config = {});

  // Takes one datagram received at `now_ns` (any monotonic clock). True when it completed a
  // message, which is then in `message` (header + payload, checked by ParseMessage; the vector's
  // old storage is reused); false while fragments are missing (or the datagram repeats one
  // already seen). An error refuses the datagram (a bad fragment header, a header that disagrees
  // with earlier fragments of its message) or a complete message that fails ParseMessage.
  Expected<bool> Add(std::span<const std::uint8_t> datagram, std::int64_t now_ns,
                     std::vector<std::uint8_t>& message);
  // Drops the incomplete messages older than the timeout (Add does this too).
  void Expire(std::int64_t now_ns);

  std::size_t in_flight() const;
  std::size_t buffered_bytes() const;  // capacity held by the in-flight buffers
  std::uint64_t completed() const { return completed_; }
  std::uint64_t dropped() const { return dropped_; }  // incomplete messages given up
  std::uint64_t refused() const { return refused_; }  // datagrams refused with an error

 private:
  struct Slot {
    bool used = false;
    FragmentHeader header;  // message_id, count, total_size of the message
    std::int64_t first_ns = 0;
    std::size_t received = 0;
    std::vector<std::uint8_t> have;  // per fragment: 1 once stored
    std::vector<std::uint8_t> bytes;
  };
  bool Finished(std::uint32_t message_id) const;
  void MarkFinished(std::uint32_t message_id);

  ReassemblyConfig config_;
  std::vector<Slot> slots_;
  std::vector<std::uint32_t> finished_;  // ring of recently completed or dropped ids
  std::size_t finished_next_ = 0;
  std::uint64_t completed_ = 0;
  std::uint64_t dropped_ = 0;
  std::uint64_t refused_ = 0;
};

}  // namespace telemesh::codec
