// Little-endian integers in byte buffers, as every telemesh file and wire format stores them
// (docs/wire-format.md, docs/codec.md, docs/formats.md). The caller guarantees the bytes exist.
#pragma once

#include <bit>
#include <cstdint>

namespace telemesh {

constexpr std::uint16_t Load16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | p[1] << 8);
}
constexpr std::uint32_t Load32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}
constexpr std::uint64_t Load64(const std::uint8_t* p) {
  return static_cast<std::uint64_t>(Load32(p)) | static_cast<std::uint64_t>(Load32(p + 4)) << 32;
}
// The low 16 bits of v.
constexpr void Store16(std::uint8_t* p, std::uint32_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
constexpr void Store32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
constexpr void Store64(std::uint8_t* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
// IEEE-754 binary32 / binary64 as their little-endian bit patterns.
constexpr float LoadF32(const std::uint8_t* p) { return std::bit_cast<float>(Load32(p)); }
constexpr double LoadF64(const std::uint8_t* p) { return std::bit_cast<double>(Load64(p)); }
constexpr void StoreF32(std::uint8_t* p, float v) { Store32(p, std::bit_cast<std::uint32_t>(v)); }
constexpr void StoreF64(std::uint8_t* p, double v) { Store64(p, std::bit_cast<std::uint64_t>(v)); }

}  // namespace telemesh
