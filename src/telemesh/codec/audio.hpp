// Audio packets (docs/audio.md): one Opus packet (libopus, RFC 6716) behind an 8-byte header, the
// payload of a MessageType::kAudio message. The wire header's capture_time_ns is the capture time
// of the first sample of the PCM frame that was encoded; the decoder's output lags its input by
// the header's pre_skip samples, so decoded sample j of a packet stamped t plays the instant
//   t + (j - pre_skip) * 1e9 / sample_rate    (DecodedSampleTimeNs)
// on the sender's capture clock, the clock of its mesh frames: that is the sync rule.
//
// Payload, little-endian:
//   0 version u8 (1) · 1 sample rate code u8 (0..4: 8, 12, 16, 24, 48 kHz) · 2 channels u8 (1, 2)
//   · 3 flags u8 (0) · 4 samples per channel u16 · 6 pre_skip u16 · 8 the Opus packet (1+ bytes)
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>

#include "telemesh/core/expected.hpp"

struct OpusEncoder;
struct OpusDecoder;

namespace telemesh::codec {

inline constexpr std::uint8_t kAudioVersion = 1;
inline constexpr std::size_t kAudioHeaderSize = 8;
// libopus's recommended packet buffer; no 10-60 ms packet is larger.
inline constexpr std::size_t kMaxOpusPacketBytes = 4000;
// Bytes an Encode() may write: size the caller's buffer with it.
inline constexpr std::size_t kMaxAudioPayloadBytes = kAudioHeaderSize + kMaxOpusPacketBytes;

enum class OpusApplication : std::uint8_t {
  kVoip,   // OPUS_APPLICATION_VOIP: speech intelligibility first
  kAudio,  // OPUS_APPLICATION_AUDIO: fidelity for music and mixed content
};

struct AudioEncoderConfig {
  std::uint32_t sample_rate = 48000;  // 8000, 12000, 16000, 24000 or 48000
  int channels = 1;                   // 1 or 2
  int frame_ms = 20;                  // packet duration: 10, 20, 40 or 60
  int bitrate_bps = 32000;            // 6000 .. 510000
  OpusApplication application = OpusApplication::kVoip;
  bool vbr = true;      // false: every packet is bitrate * duration bytes
  int complexity = 10;  // 0 (fastest) .. 10
  // 0 .. 100. Above 0 the encoder adds in-band FEC (a coarse copy of the previous frame, SILK and
  // hybrid modes: VOIP at voice bitrates) sized for this loss rate, which a decoder uses to rebuild
  // a single lost packet from the next one.
  int expected_loss_percent = 0;
};

// The checked fields of a payload; `opus` points into it.
struct AudioPacketInfo {
  std::uint32_t sample_rate = 0;
  int channels = 0;
  int samples_per_channel = 0;
  int pre_skip = 0;
  std::span<const std::uint8_t> opus;
};

// Validates every header field (version, rate code, channels, flags, a 10/20/40/60 ms frame, a
// pre_skip below 20 ms) and the Opus packet's own structure and duration against the header.
// kCorrupt / kUnsupported (another version) naming the field and its value.
Expected<AudioPacketInfo> ParseAudioPayload(std::span<const std::uint8_t> payload);

// Capture time of decoded sample `j` (per channel) of a packet stamped `capture_time_ns`.
constexpr std::int64_t DecodedSampleTimeNs(std::int64_t capture_time_ns, std::uint32_t sample_rate,
                                           int pre_skip, std::int64_t j) {
  return capture_time_ns + (j - pre_skip) * 1'000'000'000 / static_cast<std::int64_t>(sample_rate);
}

// Wraps an Opus encoder. Thread-safety: one caller at a time. Movable, not copyable.
class AudioEncoder {
 public:
  // kInvalidArgument naming the field for a config outside the ranges above.
  static Expected<AudioEncoder> Create(const AudioEncoderConfig& config);

  // Encodes one frame: `pcm` holds samples_per_frame() * channels interleaved samples. Writes the
  // payload into `out` and returns its size. kMaxAudioPayloadBytes always suffice; a smaller
  // `out` (10 bytes at least) caps the packet, and Opus codes that frame coarser. No allocation.
  Expected<std::size_t> Encode(std::span<const std::int16_t> pcm, std::span<std::uint8_t> out);

  const AudioEncoderConfig& config() const { return config_; }
  int samples_per_frame() const { return samples_per_frame_; }  // per channel
  int pre_skip() const { return pre_skip_; }  // the codec's lookahead, in samples per channel

 private:
  struct Free {
    void operator()(OpusEncoder* e) const;
  };
  AudioEncoder() = default;
  AudioEncoderConfig config_;
  std::unique_ptr<OpusEncoder, Free> enc_;
  int samples_per_frame_ = 0;
  int pre_skip_ = 0;
};

struct AudioDecoderConfig {
  std::uint32_t sample_rate = 48000;  // packets of another rate or channel count are refused
  int channels = 1;
  // Most frames concealed for one sequence gap; a longer gap conceals this many and reports the
  // rest as skipped (the player falls silent rather than buffering seconds of guesses).
  int max_concealed_frames = 5;
  // Rebuild the frame before a packet from its in-band FEC data when that frame was lost (Opus
  // conceals it as usual when the packet carries none).
  bool use_inband_fec = true;
};

struct AudioDecodeResult {
  std::uint64_t lost = 0;       // packets missing between the previous one and this one
  int concealed_frames = 0;     // frames synthesized for them, at the start of `out`
  int concealed_samples = 0;    // per channel, their total
  int samples_per_channel = 0;  // written to `out`: the concealed frames, then this packet
  bool stale = false;  // the sequence is not after the last one: nothing decoded, nothing written
};

// Wraps an Opus decoder and follows the wire header's sequence numbers to conceal lost packets
// (Opus packet-loss concealment, or in-band FEC where the next packet carries it). Thread-safety:
// one caller at a time. Movable, not copyable.
class AudioDecoder {
 public:
  static Expected<AudioDecoder> Create(const AudioDecoderConfig& config);

  // Samples `out` must hold for Decode: (max_concealed_frames + 1) 60 ms frames, all channels.
  std::size_t max_output_samples() const;

  // Decodes the payload of the audio message numbered `sequence`. A gap after the previous
  // sequence is concealed first (frames of the previous packet's duration; the last of them from
  // this packet's FEC data, see use_inband_fec); a sequence at or before the previous one is stale.
  // Every field is checked before the decoder state changes: a payload that fails ParseAudioPayload
  // or names another rate or channel count leaves it as it was. No allocation.
  Expected<AudioDecodeResult> Decode(std::uint64_t sequence, std::span<const std::uint8_t> payload,
                                     std::span<std::int16_t> out);

  // Conceals one frame for a packet that missed its play-out time (a jitter buffer's deadline):
  // writes a frame of the last packet's duration (20 ms before any) and counts that sequence as
  // used, so the packet is stale if it comes later. Returns the samples per channel written.
  Expected<int> Conceal(std::span<std::int16_t> out);

  const AudioDecoderConfig& config() const { return config_; }

 private:
  struct Free {
    void operator()(OpusDecoder* d) const;
  };
  AudioDecoder() = default;
  AudioDecoderConfig config_;
  std::unique_ptr<OpusDecoder, Free> dec_;
  bool started_ = false;
  std::uint64_t next_sequence_ = 0;
  int last_frame_samples_ = 0;
};

}  // namespace telemesh::codec
