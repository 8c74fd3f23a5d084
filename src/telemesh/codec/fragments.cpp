#include "telemesh/codec/fragments.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

// Equal slices, the last one shorter: every slice's size follows from total and count.
std::size_t Chunk(std::size_t total, std::size_t count) { return (total + count - 1) / count; }
std::size_t SliceSize(std::size_t total, std::size_t count, std::size_t index) {
  const std::size_t chunk = Chunk(total, count);
  return index + 1 < count ? chunk : total - chunk * (count - 1);
}

// Ids remembered after their message completed or was dropped, so that late duplicates do not
// open a new message (or deliver one twice).
constexpr std::size_t kFinishedIds = 64;

}  // namespace

Expected<FragmentHeader> ParseFragmentHeader(std::span<const std::uint8_t> datagram) {
  if (datagram.size() < kFragmentHeaderSize)
    return Unexpected(ErrorCode::kCorrupt, "fragment: a datagram of " +
                                               std::to_string(datagram.size()) +
                                               " bytes is shorter than the 16-byte header");
  const std::uint8_t* p = datagram.data();
  const std::uint32_t magic = Load32(p);
  if (magic != kFragmentMagic)
    return Unexpected(ErrorCode::kCorrupt,
                      "fragment header: magic " + std::to_string(magic) + " is not \"TMFG\"");
  FragmentHeader h;
  h.message_id = Load32(p + 4);
  h.index = Load16(p + 8);
  h.count = Load16(p + 10);
  h.total_size = Load32(p + 12);
  if (h.count == 0) return Unexpected(ErrorCode::kCorrupt, "fragment header: count 0");
  if (h.index >= h.count)
    return Unexpected(ErrorCode::kCorrupt, "fragment header: index " + std::to_string(h.index) +
                                               " is not below count " + std::to_string(h.count));
  const std::size_t chunk = Chunk(h.total_size, h.count);
  if (h.count > 1 && chunk * (h.count - 1u) >= h.total_size)
    return Unexpected(ErrorCode::kCorrupt, "fragment header: count " + std::to_string(h.count) +
                                               " is too many for total_size " +
                                               std::to_string(h.total_size));
  const std::size_t slice = datagram.size() - kFragmentHeaderSize;
  const std::size_t expected = SliceSize(h.total_size, h.count, h.index);
  if (slice != expected)
    return Unexpected(ErrorCode::kCorrupt,
                      "fragment header: total_size " + std::to_string(h.total_size) + " in " +
                          std::to_string(h.count) + " fragments gives fragment " +
                          std::to_string(h.index) + " " + std::to_string(expected) +
                          " bytes, the datagram carries " + std::to_string(slice));
  return h;
}

Expected<std::size_t> FragmentCount(std::size_t message_size, std::size_t mtu) {
  if (mtu <= kFragmentHeaderSize || mtu > kMaxDatagram)
    return Unexpected(ErrorCode::kInvalidArgument,
                      "fragments: mtu " + std::to_string(mtu) + " is outside [17, 65507]");
  if (message_size > 0xFFFF'FFFFu)
    return Unexpected(ErrorCode::kInvalidArgument, "fragments: a message of " +
                                                       std::to_string(message_size) +
                                                       " bytes does not fit total_size u32");
  const std::size_t payload = mtu - kFragmentHeaderSize;
  const std::size_t count = message_size == 0 ? 1 : (message_size + payload - 1) / payload;
  if (count > 0xFFFF)
    return Unexpected(ErrorCode::kInvalidArgument,
                      "fragments: a message of " + std::to_string(message_size) + " bytes needs " +
                          std::to_string(count) + " fragments at mtu " + std::to_string(mtu) +
                          " (at most 65535)");
  return count;
}

void WriteFragmentHeader(const FragmentHeader& header,
                         std::span<std::uint8_t, kFragmentHeaderSize> out) {
  Store32(out.data(), kFragmentMagic);
  Store32(out.data() + 4, header.message_id);
  Store16(out.data() + 8, header.index);
  Store16(out.data() + 10, header.count);
  Store32(out.data() + 12, header.total_size);
}

std::span<const std::uint8_t> FragmentSlice(std::span<const std::uint8_t> message,
                                            std::size_t index, std::size_t count) {
  const std::size_t chunk = Chunk(message.size(), count);
  return message.subspan(index * chunk, SliceSize(message.size(), count, index));
}

std::size_t WriteFragment(std::span<const std::uint8_t> message, std::uint32_t message_id,
                          std::size_t index, std::size_t count, std::span<std::uint8_t> out) {
  FragmentHeader h;
  h.message_id = message_id;
  h.index = static_cast<std::uint16_t>(index);
  h.count = static_cast<std::uint16_t>(count);
  h.total_size = static_cast<std::uint32_t>(message.size());
  WriteFragmentHeader(h, out.first<kFragmentHeaderSize>());
  const auto slice = FragmentSlice(message, index, count);
  if (!slice.empty()) std::memcpy(out.data() + kFragmentHeaderSize, slice.data(), slice.size());
  return kFragmentHeaderSize + slice.size();
}

Expected<std::vector<std::vector<std::uint8_t>>> FragmentMessage(
    std::span<const std::uint8_t> message, std::uint32_t message_id, std::size_t mtu) {
  auto count = FragmentCount(message.size(), mtu);
  if (!count) return Unexpected(std::move(count).error());
  std::vector<std::vector<std::uint8_t>> out(*count);
  for (std::size_t i = 0; i < *count; ++i) {
    out[i].resize(mtu);
    out[i].resize(WriteFragment(message, message_id, i, *count, out[i]));
  }
  return out;
}

Reassembler::Reassembler(ReassemblyConfig config)
    : config_(config), slots_(std::max<std::size_t>(config.max_in_flight, 1)) {
  finished_.reserve(kFinishedIds);
}

bool Reassembler::Finished(std::uint32_t message_id) const {
  return std::find(finished_.begin(), finished_.end(), message_id) != finished_.end();
}

void Reassembler::MarkFinished(std::uint32_t message_id) {
  if (finished_.size() < kFinishedIds) {
    finished_.push_back(message_id);
    return;
  }
  finished_[finished_next_] = message_id;
  finished_next_ = (finished_next_ + 1) % kFinishedIds;
}

void Reassembler::Expire(std::int64_t now_ns) {
  for (Slot& s : slots_) {
    if (s.used && now_ns - s.first_ns > config_.timeout_ns) {
      s.used = false;
      MarkFinished(s.header.message_id);
      ++dropped_;
    }
  }
}

std::size_t Reassembler::in_flight() const {
  return static_cast<std::size_t>(
      std::count_if(slots_.begin(), slots_.end(), [](const Slot& s) { return s.used; }));
}

std::size_t Reassembler::buffered_bytes() const {
  std::size_t n = 0;
  for (const Slot& s : slots_) n += s.bytes.capacity() + s.have.capacity();
  return n;
}

Expected<bool> Reassembler::Add(std::span<const std::uint8_t> datagram, std::int64_t now_ns,
                                std::vector<std::uint8_t>& message) {
  auto parsed = ParseFragmentHeader(datagram);
  if (!parsed) {
    ++refused_;
    return Unexpected(std::move(parsed).error());
  }
  const FragmentHeader& h = *parsed;
  const std::size_t max_size = MessageSize(config_.limits.max_payload);
  if (h.total_size > max_size) {
    ++refused_;
    return Unexpected(ErrorCode::kOutOfRange,
                      "fragment header: total_size " + std::to_string(h.total_size) +
                          " exceeds the largest message, " + std::to_string(max_size) + " bytes");
  }
  Expire(now_ns);
  if (Finished(h.message_id)) return false;  // a late duplicate

  Slot* slot = nullptr;
  for (Slot& s : slots_)
    if (s.used && s.header.message_id == h.message_id) slot = &s;
  if (slot != nullptr) {
    if (slot->header.count != h.count || slot->header.total_size != h.total_size) {
      ++refused_;
      return Unexpected(ErrorCode::kCorrupt,
                        "fragment header: message " + std::to_string(h.message_id) + " fragment " +
                            std::to_string(h.index) + " says count " + std::to_string(h.count) +
                            " and total_size " + std::to_string(h.total_size) +
                            ", its first fragment said " + std::to_string(slot->header.count) +
                            " and " + std::to_string(slot->header.total_size));
    }
  } else {
    // A free slot, else the oldest incomplete message gives way (it is the likeliest lost).
    for (Slot& s : slots_)
      if (!s.used) {
        slot = &s;
        break;
      }
    if (slot == nullptr) {
      slot = &*std::min_element(slots_.begin(), slots_.end(), [](const Slot& a, const Slot& b) {
        return a.first_ns < b.first_ns;
      });
      MarkFinished(slot->header.message_id);
      ++dropped_;
    }
    slot->used = true;
    slot->header = h;
    slot->first_ns = now_ns;
    slot->received = 0;
    slot->have.assign(h.count, 0);
    if (slot->bytes.capacity() < h.total_size) {
      // Exactly this size: resize alone may double, beyond the bound the header promises.
      std::vector<std::uint8_t> fresh;
      fresh.reserve(h.total_size);
      slot->bytes.swap(fresh);
    }
    slot->bytes.resize(h.total_size);
  }
  if (slot->have[h.index]) return false;  // a duplicate
  slot->have[h.index] = 1;
  ++slot->received;
  const std::size_t chunk = Chunk(h.total_size, h.count);
  const auto slice = datagram.subspan(kFragmentHeaderSize);
  if (!slice.empty())
    std::memcpy(slot->bytes.data() + std::size_t{h.index} * chunk, slice.data(), slice.size());
  if (slot->received < h.count) return false;

  slot->used = false;
  MarkFinished(h.message_id);
  auto checked = ParseMessage(slot->bytes, config_.limits);
  if (!checked) {
    ++refused_;
    return Unexpected(checked.error().code, "reassembled message " + std::to_string(h.message_id) +
                                                ": " + checked.error().message);
  }
  ++completed_;
  message.swap(slot->bytes);
  return true;
}

}  // namespace telemesh::codec
