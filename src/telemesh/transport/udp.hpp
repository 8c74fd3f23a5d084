// The optional UDP path of the relay (docs/relay.md, "UDP"): a viewer's live messages (mesh
// frames, audio) as fragments (codec/fragments.hpp) over UDP instead of its TCP/WebSocket
// connection, which keeps StreamInfo and every reliable message. The offer and the subscription
// use no new message type:
//  - the relay, right after the Welcome, sends the viewer a kStats message whose time fields are
//    all 0, `queued` a random 32-bit key and `tier` the relay's UDP port;
//  - the viewer sends from its UDP socket the 12-byte datagram "TMUD" · client_id u32 · key u32
//    (little-endian) to that port; the relay checks both and sends to the datagram's source.
// No Asio in this header.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>

#include "telemesh/codec/messages.hpp"

namespace telemesh::transport {

inline constexpr std::size_t kUdpSubscriptionSize = 12;

struct UdpSubscription {
  std::uint32_t client_id = 0;
  std::uint32_t key = 0;
};

std::array<std::uint8_t, kUdpSubscriptionSize> WriteUdpSubscription(const UdpSubscription& s);
// The subscription in `datagram`, or nullopt when it is not one (size, magic).
std::optional<UdpSubscription> ParseUdpSubscription(std::span<const std::uint8_t> datagram);

// The relay's UDP offer as a Stats message, and the test for one: (key, port), or nullopt for
// ordinary stats.
codec::Stats MakeUdpOffer(std::uint32_t key, std::uint16_t port);
struct UdpOffer {
  std::uint32_t key = 0;
  std::uint16_t port = 0;
};
std::optional<UdpOffer> AsUdpOffer(const codec::Stats& stats);

}  // namespace telemesh::transport
