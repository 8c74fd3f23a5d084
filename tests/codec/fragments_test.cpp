// Wire messages over datagrams: exact round trips through shuffled and duplicated fragments, loss
// of one fragment losing one message only, refusals naming the field, memory bounded under garbage.
#include "telemesh/codec/fragments.hpp"

#include <algorithm>
#include <random>

#include <gtest/gtest.h>

namespace telemesh::codec {
namespace {

std::vector<std::uint8_t> MeshMessage(std::size_t payload_size, std::uint64_t sequence) {
  std::vector<std::uint8_t> payload(payload_size);
  std::mt19937 rng(static_cast<std::uint32_t>(sequence * 7919 + payload_size));
  for (auto& b : payload) b = static_cast<std::uint8_t>(rng());
  MessageHeader h;
  h.type = MessageType::kMeshFrame;
  h.flags = kFlagKeyframe;
  h.sequence = sequence;
  std::vector<std::uint8_t> out;
  AppendMessage(h, payload, out);
  return out;
}

constexpr std::int64_t kMs = 1'000'000;

TEST(Fragments, RoundTripShuffledAndDuplicated) {
  std::mt19937 rng(5);
  Reassembler r;
  std::vector<std::uint8_t> out;
  const std::size_t sizes[] = {0, 1, 1143, 1144, 1145, 5000, 65536, 200 * 1024};
  std::uint32_t id = 0;
  for (const std::size_t size : sizes) {
    const auto message = MeshMessage(size, id);
    auto frags = FragmentMessage(message, id++);
    ASSERT_TRUE(frags) << frags.error().message;
    const auto count = FragmentCount(message.size());
    ASSERT_TRUE(count);
    EXPECT_EQ(frags->size(), *count);
    EXPECT_EQ(*count, (message.size() + 1183) / 1184);
    for (const auto& f : *frags) EXPECT_LE(f.size(), kDefaultMtu);
    // Every fragment twice, in a random order.
    auto sent = *frags;
    sent.insert(sent.end(), frags->begin(), frags->end());
    std::shuffle(sent.begin(), sent.end(), rng);
    int completions = 0;
    for (const auto& f : sent) {
      auto done = r.Add(f, 0, out);
      ASSERT_TRUE(done) << done.error().message;
      if (*done) {
        ++completions;
        EXPECT_EQ(out, message) << size;
      }
    }
    EXPECT_EQ(completions, 1) << size;
  }
  EXPECT_EQ(r.completed(), std::size(sizes));
  EXPECT_EQ(r.in_flight(), 0u);
  EXPECT_EQ(r.dropped(), 0u);
}

TEST(Fragments, ALostFragmentLosesThatMessageOnly) {
  Reassembler r;
  std::vector<std::uint8_t> out;
  std::vector<std::uint64_t> delivered;
  for (std::uint32_t id = 0; id < 20; ++id) {
    auto frags = FragmentMessage(MeshMessage(30'000, id), id);
    ASSERT_TRUE(frags);
    for (std::size_t i = 0; i < frags->size(); ++i) {
      if (id == 5 && i == 3) continue;  // lost
      auto done = r.Add((*frags)[i], id * 33 * kMs, out);
      ASSERT_TRUE(done) << done.error().message;
      if (*done) delivered.push_back(ParseHeader(out, {})->sequence);
    }
  }
  std::vector<std::uint64_t> expected;
  for (std::uint64_t s = 0; s < 20; ++s)
    if (s != 5) expected.push_back(s);
  EXPECT_EQ(delivered, expected);
  EXPECT_EQ(r.dropped(), 1u);  // message 5, by its timeout
  EXPECT_EQ(r.in_flight(), 0u);
}

TEST(Fragments, OldestIncompleteMessageGivesWayWhenFull) {
  ReassemblyConfig config;
  config.max_in_flight = 2;
  Reassembler r(config);
  std::vector<std::uint8_t> out;
  std::vector<std::vector<std::vector<std::uint8_t>>> frags;
  for (std::uint32_t id = 0; id < 3; ++id)
    frags.push_back(*FragmentMessage(MeshMessage(5000, id), id));
  // The first fragment of each: three messages, two slots.
  for (std::uint32_t id = 0; id < 3; ++id) ASSERT_FALSE(*r.Add(frags[id][0], id, out));
  EXPECT_EQ(r.in_flight(), 2u);
  EXPECT_EQ(r.dropped(), 1u);
  // Message 0 was dropped: its remaining fragments do not reopen it; 1 and 2 complete.
  for (std::size_t i = 1; i < frags[0].size(); ++i) EXPECT_FALSE(*r.Add(frags[0][i], 3, out));
  int completions = 0;
  for (std::uint32_t id = 1; id < 3; ++id)
    for (std::size_t i = 1; i < frags[id].size(); ++i) completions += *r.Add(frags[id][i], 3, out);
  EXPECT_EQ(completions, 2);
}

std::string ErrorOf(Reassembler& r, std::span<const std::uint8_t> datagram) {
  std::vector<std::uint8_t> out;
  auto done = r.Add(datagram, 0, out);
  return done ? std::string("accepted") : done.error().message;
}

TEST(Fragments, ForgedHeadersAreRefusedNamingTheField) {
  Reassembler r;
  const auto message = MeshMessage(3000, 1);
  auto good = (*FragmentMessage(message, 9))[0];
  auto forged = [&](std::size_t offset, std::uint32_t value, int bytes) {
    auto d = good;
    for (int i = 0; i < bytes; ++i)
      d[offset + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(value >> (8 * i));
    return d;
  };
  EXPECT_EQ(ErrorOf(r, std::span(good).first(10)),
            "fragment: a datagram of 10 bytes is shorter than the 16-byte header");
  EXPECT_NE(ErrorOf(r, forged(0, 0x12345678, 4)).find("magic"), std::string::npos);
  EXPECT_EQ(ErrorOf(r, forged(10, 0, 2)), "fragment header: count 0");
  EXPECT_EQ(ErrorOf(r, forged(8, 3, 2)), "fragment header: index 3 is not below count 3");
  EXPECT_NE(ErrorOf(r, forged(12, 100, 4)).find("total_size 100 in 3 fragments"),
            std::string::npos);
  EXPECT_NE(ErrorOf(r, forged(10, 60000, 2)).find("count 60000 is too many"), std::string::npos);
  // Oversized: a header whose slices agree but whose total exceeds the wire limit.
  ReassemblyConfig small;
  small.limits.max_payload = 1000;
  Reassembler rs(small);
  EXPECT_NE(ErrorOf(rs, good).find("total_size 3040 exceeds the largest message, 1040"),
            std::string::npos);
  // A later fragment that disagrees with the first one's header.
  EXPECT_EQ(ErrorOf(r, good), "accepted");
  auto other = (*FragmentMessage(MeshMessage(2000, 1), 9))[1];
  EXPECT_NE(ErrorOf(r, other).find("its first fragment said 3 and 3040"), std::string::npos);
  // A corrupted slice: the reassembled message fails the wire CRC.
  auto frags = *FragmentMessage(message, 10);
  frags[1][100] ^= 1;
  std::vector<std::uint8_t> out;
  std::string last;
  for (const auto& f : frags)
    if (auto d = r.Add(f, 0, out); !d) last = d.error().message;
  EXPECT_EQ(last.rfind("reassembled message 10: ", 0), 0u) << last;
  EXPECT_NE(last.find("crc32c"), std::string::npos) << last;
  EXPECT_EQ(FragmentCount(10, 16).error().message, "fragments: mtu 16 is outside [17, 65507]");
  EXPECT_NE(FragmentCount(100'000'000, 1200).error().message.find("at most 65535"),
            std::string::npos);
}

TEST(Fragments, MemoryStaysBoundedUnderGarbage) {
  ReassemblyConfig config;
  config.limits.max_payload = 1u << 20;
  Reassembler r(config);
  std::mt19937 rng(11);
  std::vector<std::uint8_t> out, d;
  const std::size_t bound = config.max_in_flight * (MessageSize(config.limits.max_payload) + 65536);
  for (int i = 0; i < 20000; ++i) {
    // Valid-looking headers with random ids, sizes and slices (each opens a message), and noise.
    const auto total =
        static_cast<std::uint32_t>(rng() % (MessageSize(config.limits.max_payload) + 1));
    const std::uint16_t count = static_cast<std::uint16_t>(1 + total / 1184 + rng() % 2);
    FragmentHeader h{static_cast<std::uint32_t>(rng()), static_cast<std::uint16_t>(rng() % count),
                     count, total};
    d.assign(kFragmentHeaderSize, 0);
    WriteFragmentHeader(h, std::span<std::uint8_t, kFragmentHeaderSize>(d.data(), 16));
    d.resize(kFragmentHeaderSize + (i % 3 == 0 ? rng() % 1300 : (total + count - 1) / count));
    for (std::size_t k = kFragmentHeaderSize; k < d.size(); ++k)
      d[k] = static_cast<std::uint8_t>(rng());
    (void)r.Add(d, i * kMs / 10, out);
    ASSERT_LE(r.in_flight(), config.max_in_flight);
    ASSERT_LE(r.buffered_bytes(), bound);
  }
  EXPECT_EQ(r.completed(), 0u);
  EXPECT_GT(r.dropped(), 1000u);
}

}  // namespace
}  // namespace telemesh::codec
