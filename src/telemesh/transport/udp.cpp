#include "telemesh/transport/udp.hpp"

#include "telemesh/core/little_endian.hpp"

namespace telemesh::transport {
namespace {

constexpr std::array<std::uint8_t, 4> kSubscriptionMagic = {'T', 'M', 'U', 'D'};

}  // namespace

std::array<std::uint8_t, kUdpSubscriptionSize> WriteUdpSubscription(const UdpSubscription& s) {
  std::array<std::uint8_t, kUdpSubscriptionSize> out{};
  for (std::size_t i = 0; i < 4; ++i) out[i] = kSubscriptionMagic[i];
  Store32(out.data() + 4, s.client_id);
  Store32(out.data() + 8, s.key);
  return out;
}

std::optional<UdpSubscription> ParseUdpSubscription(std::span<const std::uint8_t> datagram) {
  if (datagram.size() != kUdpSubscriptionSize) return std::nullopt;
  for (std::size_t i = 0; i < 4; ++i)
    if (datagram[i] != kSubscriptionMagic[i]) return std::nullopt;
  return UdpSubscription{Load32(datagram.data() + 4), Load32(datagram.data() + 8)};
}

codec::Stats MakeUdpOffer(std::uint32_t key, std::uint16_t port) {
  codec::Stats s;
  s.queued = key;
  s.tier = port;
  return s;
}

std::optional<UdpOffer> AsUdpOffer(const codec::Stats& s) {
  // Ordinary stats carry at least one clock field; the offer carries none, and a port.
  if (s.client_time_ns != 0 || s.relay_receive_ns != 0 || s.relay_send_ns != 0 ||
      s.echo_client_time_ns != 0 || s.tier == 0 || s.tier > 0xFFFF)
    return std::nullopt;
  return UdpOffer{s.queued, static_cast<std::uint16_t>(s.tier)};
}

}  // namespace telemesh::transport
