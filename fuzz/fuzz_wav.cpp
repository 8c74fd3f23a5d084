// Fuzzes the WAV reader (io/wav.hpp): the header walk and both sample conversions.
#include <cstddef>
#include <cstdint>
#include <span>

#include "telemesh/io/wav.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  if (auto info = telemesh::io::ParseWavHeader(bytes)) {
    // A parsed header promises its samples lie inside the bytes.
    const std::size_t width = static_cast<std::size_t>(info->bits_per_sample / 8);
    const std::size_t end = info->data_offset + static_cast<std::size_t>(info->frames) *
                                                    static_cast<std::size_t>(info->channels) *
                                                    width;
    if (end > size) __builtin_trap();
  }
  (void)telemesh::io::DecodeWav(bytes);
  (void)telemesh::io::DecodeWavFloat(bytes);
  return 0;
}
