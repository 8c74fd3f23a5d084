// Fuzzes the audio packet parser and the Opus decoder behind it (codec/audio.hpp): the input as
// one payload, then as a stream of payloads (each prefixed by a length byte and a sequence step)
// through one decoder, so loss concealment, stale packets and refused packets mix.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "telemesh/codec/audio.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace telemesh::codec;
  const std::span<const std::uint8_t> bytes(data, size);
  auto first = ParseAudioPayload(bytes);
  AudioDecoderConfig config;
  if (first) {
    config.sample_rate = first->sample_rate;
    config.channels = first->channels;
  }
  auto dec = AudioDecoder::Create(config);
  if (!dec) __builtin_trap();
  static std::vector<std::int16_t> out;
  out.resize(dec->max_output_samples());
  (void)dec->Decode(0, bytes, out);
  std::uint64_t sequence = 1;
  for (std::size_t at = 0; at + 2 <= size;) {
    const std::size_t len = data[at];
    const int step = data[at + 1] % 8;  // 0: stale, 1: in order, more: a gap
    at += 2;
    const std::size_t n = len < size - at ? len : size - at;
    sequence =
        step == 0 && sequence > 0 ? sequence - 1 : sequence + static_cast<std::uint64_t>(step);
    if (step == 7) {
      (void)dec->Conceal(out);
    } else if (auto r = dec->Decode(sequence, bytes.subspan(at, n), out)) {
      const std::size_t written = static_cast<std::size_t>(r->samples_per_channel) *
                                  static_cast<std::size_t>(config.channels);
      if (written > out.size()) __builtin_trap();
    }
    at += n;
  }
  return 0;
}
