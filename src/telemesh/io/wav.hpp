// WAV (RIFF WAVE) audio files: PCM 16/24/32-bit integer and 32-bit float, WAVE_FORMAT_EXTENSIBLE
// included, 1 to 8 channels, unknown chunks skipped (docs/audio.md). The decoder distrusts its
// input: every chunk size is checked against the bytes that follow before anything is read or
// allocated, and every defect is an Error naming the chunk, field and value.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::io {

// How the samples are stored in the file.
enum class WavSampleFormat : std::uint8_t { kInt16, kInt24, kInt32, kFloat32 };

// What the header says, without converting the samples.
struct WavInfo {
  std::uint32_t sample_rate = 0;  // frames per second, 1 .. 768000
  int channels = 0;               // 1 .. 8
  WavSampleFormat format = WavSampleFormat::kInt16;
  int bits_per_sample = 16;     // container bits: 16, 24 or 32
  bool extensible = false;      // the fmt chunk is WAVE_FORMAT_EXTENSIBLE
  std::int64_t frames = 0;      // samples per channel in the data chunk
  std::size_t data_offset = 0;  // byte offset of the first sample
};

// Interleaved 16-bit PCM, as the audio sources and the Opus encoder take it.
struct WavAudio {
  std::uint32_t sample_rate = 48000;
  int channels = 1;
  std::vector<std::int16_t> samples;  // frames * channels values, channel-interleaved
  WavSampleFormat stored_as = WavSampleFormat::kInt16;

  std::int64_t frames() const {
    return channels > 0 ? static_cast<std::int64_t>(samples.size()) / channels : 0;
  }
};

// Interleaved float PCM in [-1, 1] (32-bit float files may hold values outside it; they are kept).
struct WavAudioF {
  std::uint32_t sample_rate = 48000;
  int channels = 1;
  std::vector<float> samples;
  WavSampleFormat stored_as = WavSampleFormat::kFloat32;
};

// Parses the RIFF/fmt/data structure. Requirements: a RIFF size that the bytes hold (a truncated
// file is an error, trailing bytes beyond it are ignored), exactly one fmt chunk before the data
// chunk, block align == channels * bits / 8, a data chunk that is a whole number of frames.
// kCorrupt for broken structure, kUnsupported for valid WAVs of another kind (8-bit, A-law, 64-bit
// float), kOutOfRange for absurd values (0 or > 8 channels, sample rate 0 or > 768 kHz).
Expected<WavInfo> ParseWavHeader(std::span<const std::uint8_t> bytes);

// Decodes to int16. 24/32-bit integers are rounded to the nearest 16-bit value (ties away from
// zero, clamped to 32767); floats are scaled by 32768, rounded and clamped to [-32768, 32767], so
// int16 -> float (x / 32768) -> int16 is exact. A non-finite float sample is kCorrupt.
Expected<WavAudio> DecodeWav(std::span<const std::uint8_t> bytes);
// Decodes to float: integers are divided by 2^(bits-1) (int16 x -> x / 32768); floats are copied.
Expected<WavAudioF> DecodeWavFloat(std::span<const std::uint8_t> bytes);

// A 16-bit PCM WAV: WAVE_FORMAT_PCM for 1 or 2 channels, WAVE_FORMAT_EXTENSIBLE (channel mask 0,
// "unassigned") for more, as the format's specification asks. Preconditions checked
// (kInvalidArgument): 1 <= channels <= 8, sample_rate in 1 .. 768000, samples.size() a multiple of
// channels, data under 4 GiB. DecodeWav(EncodeWav(x)) returns x exactly.
Expected<std::vector<std::uint8_t>> EncodeWav(std::span<const std::int16_t> samples,
                                              std::uint32_t sample_rate, int channels);

// The file versions; errors name the file.
Expected<WavAudio> ReadWav(const std::filesystem::path& path);
Expected<WavInfo> ReadWavHeader(const std::filesystem::path& path);
Status WriteWav(const std::filesystem::path& path, std::span<const std::int16_t> samples,
                std::uint32_t sample_rate, int channels);

}  // namespace telemesh::io
