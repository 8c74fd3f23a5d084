#include "telemesh/codec/audio.hpp"

#include <opus.h>

#include <algorithm>
#include <limits>

#include <fmt/format.h>

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

constexpr std::uint32_t kRates[] = {8000, 12000, 16000, 24000, 48000};

int RateCode(std::uint32_t rate) {
  for (int i = 0; i < 5; ++i)
    if (kRates[i] == rate) return i;
  return -1;
}

bool IsFrameMs(int ms) { return ms == 10 || ms == 20 || ms == 40 || ms == 60; }

int FrameSamples(std::uint32_t rate, int ms) {
  return static_cast<int>(rate / 1000 * static_cast<std::uint32_t>(ms));
}

Error Bad(const std::string& what) { return Error{ErrorCode::kCorrupt, "audio payload: " + what}; }

Error Invalid(const std::string& what) { return Error{ErrorCode::kInvalidArgument, what}; }

}  // namespace

Expected<AudioPacketInfo> ParseAudioPayload(std::span<const std::uint8_t> payload) {
  if (payload.size() <= kAudioHeaderSize) {
    return Unexpected(Bad(fmt::format("{} bytes, needs an {}-byte header and 1+ Opus bytes",
                                      payload.size(), kAudioHeaderSize)));
  }
  const std::uint8_t* p = payload.data();
  if (p[0] != kAudioVersion) {
    return Unexpected(
        Error{ErrorCode::kUnsupported,
              fmt::format("audio payload: version {} is not {}", p[0], kAudioVersion)});
  }
  if (p[1] >= 5) {
    return Unexpected(Bad(fmt::format("sample rate code {} is not 0 .. 4", p[1])));
  }
  AudioPacketInfo info;
  info.sample_rate = kRates[p[1]];
  if (p[2] != 1 && p[2] != 2)
    return Unexpected(Bad(fmt::format("channels {} is not 1 or 2", p[2])));
  info.channels = p[2];
  if (p[3] != 0) return Unexpected(Bad(fmt::format("flags 0x{:02X} are not 0", p[3])));
  info.samples_per_channel = Load16(p + 4);
  const int per_ms = static_cast<int>(info.sample_rate / 1000);
  if (info.samples_per_channel % per_ms != 0 || !IsFrameMs(info.samples_per_channel / per_ms)) {
    return Unexpected(Bad(fmt::format("samples per channel {} is not 10, 20, 40 or 60 ms at {} Hz",
                                      info.samples_per_channel, info.sample_rate)));
  }
  info.pre_skip = Load16(p + 6);
  if (info.pre_skip >= 20 * per_ms) {
    return Unexpected(Bad(fmt::format("pre_skip {} is not below 20 ms ({} samples) at {} Hz",
                                      info.pre_skip, 20 * per_ms, info.sample_rate)));
  }
  info.opus = payload.subspan(kAudioHeaderSize);
  if (info.opus.size() > kMaxOpusPacketBytes) {
    return Unexpected(Bad(
        fmt::format("Opus packet of {} bytes exceeds {}", info.opus.size(), kMaxOpusPacketBytes)));
  }
  const auto len = static_cast<opus_int32>(info.opus.size());
  // opus_packet_parse checks the TOC byte, frame count and frame lengths (RFC 6716 section 3.4).
  const unsigned char* frames[48];
  opus_int16 sizes[48];
  const int nb = opus_packet_parse(info.opus.data(), len, nullptr, frames, sizes, nullptr);
  if (nb < 0) {
    return Unexpected(Bad(fmt::format("Opus packet of {} bytes is malformed ({})", info.opus.size(),
                                      opus_strerror(nb))));
  }
  const int n =
      opus_packet_get_nb_samples(info.opus.data(), len, static_cast<opus_int32>(info.sample_rate));
  if (n != info.samples_per_channel) {
    return Unexpected(Bad(fmt::format("samples per channel {} but the Opus packet holds {}",
                                      info.samples_per_channel, n)));
  }
  if (opus_packet_get_nb_channels(info.opus.data()) > info.channels) {
    // A stereo packet decodes into mono too, but a sender that says mono and codes stereo is
    // broken; refuse it so every field means what it says.
    return Unexpected(Bad(fmt::format("channels {} but the Opus packet is stereo", info.channels)));
  }
  return info;
}

void AudioEncoder::Free::operator()(OpusEncoder* e) const { opus_encoder_destroy(e); }
void AudioDecoder::Free::operator()(OpusDecoder* d) const { opus_decoder_destroy(d); }

Expected<AudioEncoder> AudioEncoder::Create(const AudioEncoderConfig& c) {
  if (RateCode(c.sample_rate) < 0) {
    return Unexpected(Invalid(fmt::format(
        "audio encoder: sample_rate {} is not 8000, 12000, 16000, 24000 or 48000", c.sample_rate)));
  }
  if (c.channels != 1 && c.channels != 2)
    return Unexpected(Invalid(fmt::format("audio encoder: channels {} is not 1 or 2", c.channels)));
  if (!IsFrameMs(c.frame_ms)) {
    return Unexpected(
        Invalid(fmt::format("audio encoder: frame_ms {} is not 10, 20, 40 or 60", c.frame_ms)));
  }
  if (c.bitrate_bps < 6000 || c.bitrate_bps > 510000) {
    return Unexpected(
        Invalid(fmt::format("audio encoder: bitrate_bps {} is not 6000 .. 510000", c.bitrate_bps)));
  }
  if (c.expected_loss_percent < 0 || c.expected_loss_percent > 100) {
    return Unexpected(Invalid(fmt::format("audio encoder: expected_loss_percent {} is not 0 .. 100",
                                          c.expected_loss_percent)));
  }
  if (c.complexity < 0 || c.complexity > 10) {
    return Unexpected(
        Invalid(fmt::format("audio encoder: complexity {} is not 0 .. 10", c.complexity)));
  }
  AudioEncoder e;
  e.config_ = c;
  int err = OPUS_OK;
  const int app =
      c.application == OpusApplication::kVoip ? OPUS_APPLICATION_VOIP : OPUS_APPLICATION_AUDIO;
  e.enc_.reset(opus_encoder_create(static_cast<opus_int32>(c.sample_rate), c.channels, app, &err));
  if (err != OPUS_OK || !e.enc_) {
    return MakeError(ErrorCode::kInternal,
                     fmt::format("opus_encoder_create failed: {}", opus_strerror(err)));
  }
  OpusEncoder* enc = e.enc_.get();
  opus_int32 lookahead = 0;
  if (opus_encoder_ctl(enc, OPUS_SET_BITRATE(c.bitrate_bps)) != OPUS_OK ||
      opus_encoder_ctl(enc, OPUS_SET_INBAND_FEC(c.expected_loss_percent > 0 ? 1 : 0)) != OPUS_OK ||
      opus_encoder_ctl(enc, OPUS_SET_PACKET_LOSS_PERC(c.expected_loss_percent)) != OPUS_OK ||
      opus_encoder_ctl(enc, OPUS_SET_VBR(c.vbr ? 1 : 0)) != OPUS_OK ||
      opus_encoder_ctl(enc, OPUS_SET_COMPLEXITY(c.complexity)) != OPUS_OK ||
      opus_encoder_ctl(enc, OPUS_GET_LOOKAHEAD(&lookahead)) != OPUS_OK) {
    return MakeError(ErrorCode::kInternal, "opus_encoder_ctl refused a setting");
  }
  e.samples_per_frame_ = FrameSamples(c.sample_rate, c.frame_ms);
  e.pre_skip_ = static_cast<int>(lookahead);
  return e;
}

Expected<std::size_t> AudioEncoder::Encode(std::span<const std::int16_t> pcm,
                                           std::span<std::uint8_t> out) {
  const std::size_t want =
      static_cast<std::size_t>(samples_per_frame_) * static_cast<std::size_t>(config_.channels);
  if (pcm.size() != want) {
    return Unexpected(Invalid(fmt::format("audio encoder: {} samples, a {} ms frame is {}",
                                          pcm.size(), config_.frame_ms, want)));
  }
  if (out.size() < kAudioHeaderSize + 2) {
    return Unexpected(
        Invalid(fmt::format("audio encoder: output buffer of {} bytes is too small ({} at least)",
                            out.size(), kAudioHeaderSize + 2)));
  }
  const std::size_t room = std::min(out.size() - kAudioHeaderSize, kMaxOpusPacketBytes);
  const opus_int32 n = opus_encode(enc_.get(), pcm.data(), samples_per_frame_,
                                   out.data() + kAudioHeaderSize, static_cast<opus_int32>(room));
  if (n == OPUS_BUFFER_TOO_SMALL) {
    return Unexpected(Invalid(fmt::format(
        "audio encoder: output buffer of {} bytes is too small for this packet", out.size())));
  }
  if (n < 0) {
    return MakeError(ErrorCode::kInternal, fmt::format("opus_encode failed: {}", opus_strerror(n)));
  }
  std::uint8_t* h = out.data();
  h[0] = kAudioVersion;
  h[1] = static_cast<std::uint8_t>(RateCode(config_.sample_rate));
  h[2] = static_cast<std::uint8_t>(config_.channels);
  h[3] = 0;
  Store16(h + 4, samples_per_frame_);
  Store16(h + 6, pre_skip_);
  return kAudioHeaderSize + static_cast<std::size_t>(n);
}

Expected<AudioDecoder> AudioDecoder::Create(const AudioDecoderConfig& c) {
  if (RateCode(c.sample_rate) < 0) {
    return Unexpected(Invalid(fmt::format(
        "audio decoder: sample_rate {} is not 8000, 12000, 16000, 24000 or 48000", c.sample_rate)));
  }
  if (c.channels != 1 && c.channels != 2)
    return Unexpected(Invalid(fmt::format("audio decoder: channels {} is not 1 or 2", c.channels)));
  if (c.max_concealed_frames < 0 || c.max_concealed_frames > 50) {
    return Unexpected(Invalid(fmt::format("audio decoder: max_concealed_frames {} is not 0 .. 50",
                                          c.max_concealed_frames)));
  }
  AudioDecoder d;
  d.config_ = c;
  int err = OPUS_OK;
  d.dec_.reset(opus_decoder_create(static_cast<opus_int32>(c.sample_rate), c.channels, &err));
  if (err != OPUS_OK || !d.dec_) {
    return MakeError(ErrorCode::kInternal,
                     fmt::format("opus_decoder_create failed: {}", opus_strerror(err)));
  }
  d.last_frame_samples_ = FrameSamples(c.sample_rate, 20);
  return d;
}

std::size_t AudioDecoder::max_output_samples() const {
  return static_cast<std::size_t>(config_.max_concealed_frames + 1) *
         static_cast<std::size_t>(FrameSamples(config_.sample_rate, 60)) *
         static_cast<std::size_t>(config_.channels);
}

Expected<AudioDecodeResult> AudioDecoder::Decode(std::uint64_t sequence,
                                                 std::span<const std::uint8_t> payload,
                                                 std::span<std::int16_t> out) {
  TELEMESH_ASSIGN_OR_RETURN(const AudioPacketInfo info, ParseAudioPayload(payload));
  if (info.sample_rate != config_.sample_rate || info.channels != config_.channels) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("audio payload: {} Hz, {} channel(s), but the decoder is {} Hz, "
                    "{} channel(s)",
                    info.sample_rate, info.channels, config_.sample_rate, config_.channels));
  }
  AudioDecodeResult r;
  if (started_ && sequence < next_sequence_) {
    r.stale = true;
    return r;
  }
  r.lost = started_ ? sequence - next_sequence_ : 0;
  r.concealed_frames = static_cast<int>(
      std::min<std::uint64_t>(r.lost, static_cast<std::uint64_t>(config_.max_concealed_frames)));
  const std::size_t ch = static_cast<std::size_t>(config_.channels);
  const std::size_t need = (static_cast<std::size_t>(r.concealed_frames) *
                                static_cast<std::size_t>(last_frame_samples_) +
                            static_cast<std::size_t>(info.samples_per_channel)) *
                           ch;
  if (out.size() < need) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("audio decoder: output of {} samples, {} needed", out.size(), need));
  }
  std::size_t at = 0;
  // The frame just before this packet comes from the packet's in-band FEC data where it has some
  // (and the gap was concealed whole, so that frame is the one it protects); libopus conceals it
  // when the packet has none. Earlier frames: opus_decode with no data, packet-loss concealment
  // (RFC 6716 section 4.4).
  const bool fec =
      config_.use_inband_fec && r.lost == static_cast<std::uint64_t>(r.concealed_frames);
  for (int i = 0; i < r.concealed_frames; ++i) {
    const bool from_fec = fec && i + 1 == r.concealed_frames;
    const int n =
        from_fec
            ? opus_decode(dec_.get(), info.opus.data(), static_cast<opus_int32>(info.opus.size()),
                          out.data() + at * ch, last_frame_samples_, 1)
            : opus_decode(dec_.get(), nullptr, 0, out.data() + at * ch, last_frame_samples_, 0);
    if (n < 0) {
      return MakeError(ErrorCode::kInternal,
                       fmt::format("opus_decode (concealment) failed: {}", opus_strerror(n)));
    }
    at += static_cast<std::size_t>(n);
  }
  r.concealed_samples = static_cast<int>(at);
  const int n = opus_decode(dec_.get(), info.opus.data(), static_cast<opus_int32>(info.opus.size()),
                            out.data() + at * ch, info.samples_per_channel, 0);
  if (n < 0) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("audio payload: Opus packet of {} bytes does not decode: {}",
                                 info.opus.size(), opus_strerror(n)));
  }
  at += static_cast<std::size_t>(n);
  r.samples_per_channel = static_cast<int>(at);
  started_ = true;
  next_sequence_ = sequence + 1;
  last_frame_samples_ = info.samples_per_channel;
  return r;
}

Expected<int> AudioDecoder::Conceal(std::span<std::int16_t> out) {
  const std::size_t need =
      static_cast<std::size_t>(last_frame_samples_) * static_cast<std::size_t>(config_.channels);
  if (out.size() < need) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("audio decoder: output of {} samples, {} needed", out.size(), need));
  }
  const int n = opus_decode(dec_.get(), nullptr, 0, out.data(), last_frame_samples_, 0);
  if (n < 0) {
    return MakeError(ErrorCode::kInternal,
                     fmt::format("opus_decode (concealment) failed: {}", opus_strerror(n)));
  }
  if (started_) ++next_sequence_;
  return n;
}

}  // namespace telemesh::codec
