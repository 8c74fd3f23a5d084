// Opus audio packets: a sine keeps its frequency and energy through the codec, the decoded delay
// is the header's pre_skip (the sync rule), packet sizes follow the bitrate, lost packets are
// concealed and the stream recovers, and every malformed payload field is refused by name.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

#include "telemesh/codec/audio.hpp"
#include "telemesh/codec/wire.hpp"
#include "telemesh/io/audio_source.hpp"

namespace telemesh::codec {
namespace {

using Pcm = std::vector<std::int16_t>;
using Packet = std::vector<std::uint8_t>;

Pcm Sine(double hz, std::size_t n, double rate = 48000, double amplitude = 0.5) {
  Pcm x(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = static_cast<std::int16_t>(
        std::lround(amplitude * 32767.0 *
                    std::sin(2.0 * std::numbers::pi * hz * static_cast<double>(i) / rate)));
  }
  return x;
}

// A 300-3000 Hz linear chirp: its autocorrelation has one sharp peak, so the codec delay shows.
Pcm Chirp(std::size_t n, double rate = 48000) {
  Pcm x(n);
  const double T = static_cast<double>(n) / rate;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / rate;
    const double phase = 2.0 * std::numbers::pi * (300.0 * t + 0.5 * (2700.0 / T) * t * t);
    x[i] = static_cast<std::int16_t>(std::lround(0.4 * 32767.0 * std::sin(phase)));
  }
  return x;
}

std::vector<Packet> EncodeAll(AudioEncoder& enc, const Pcm& pcm) {
  const std::size_t frame =
      static_cast<std::size_t>(enc.samples_per_frame() * enc.config().channels);
  std::vector<Packet> out;
  Packet buf(kMaxAudioPayloadBytes);
  for (std::size_t at = 0; at + frame <= pcm.size(); at += frame) {
    auto n = enc.Encode(std::span<const std::int16_t>(pcm).subspan(at, frame), buf);
    EXPECT_TRUE(n) << n.error().message;
    if (!n) return {};
    out.emplace_back(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(*n));
  }
  return out;
}

// Decodes packets numbered from 0, skipping the indices in `drop`; returns the output stream.
Pcm DecodeAll(AudioDecoder& dec, const std::vector<Packet>& packets,
              const std::vector<std::size_t>& drop = {}) {
  Pcm out, buf(dec.max_output_samples());
  for (std::size_t k = 0; k < packets.size(); ++k) {
    if (std::find(drop.begin(), drop.end(), k) != drop.end()) continue;
    auto r = dec.Decode(k, packets[k], buf);
    EXPECT_TRUE(r) << r.error().message;
    if (!r) return out;
    out.insert(out.end(), buf.begin(),
               buf.begin() + r->samples_per_channel * dec.config().channels);
  }
  return out;
}

// SNR in dB of `y` against `x` delayed by `lag`, over output samples [from, to).
double SnrDb(const Pcm& x, const Pcm& y, int lag, std::size_t from, std::size_t to) {
  double signal = 0, noise = 0;
  for (std::size_t j = from; j < to; ++j) {
    const double a = x[j - static_cast<std::size_t>(lag)], b = y[j];
    signal += a * a;
    noise += (a - b) * (a - b);
  }
  return 10.0 * std::log10(signal / std::max(noise, 1e-9));
}

double Rms(const Pcm& x, std::size_t from, std::size_t to) {
  double e = 0;
  for (std::size_t j = from; j < to; ++j) e += static_cast<double>(x[j]) * x[j];
  return std::sqrt(e / static_cast<double>(to - from));
}

// The frequency (Hz) of the largest DFT magnitude in [lo, hi] Hz at `step` Hz over y[from, to)
// (Goertzel's algorithm per frequency).
double PeakHz(const Pcm& y, std::size_t from, std::size_t to, double lo, double hi, double rate,
              double step = 1.0) {
  double best = 0, best_hz = 0;
  for (double hz = lo; hz <= hi; hz += step) {
    const double c = 2.0 * std::cos(2.0 * std::numbers::pi * hz / rate);
    double s1 = 0, s2 = 0;
    for (std::size_t j = from; j < to; ++j) {
      const double s = y[j] + c * s1 - s2;
      s2 = s1;
      s1 = s;
    }
    const double power = s1 * s1 + s2 * s2 - c * s1 * s2;
    if (power > best) best = power, best_hz = hz;
  }
  return best_hz;
}

TEST(AudioCodec, SineKeepsFrequencyAndEnergy) {
  auto enc = AudioEncoder::Create({});  // 48 kHz mono, 20 ms, 32 kbit/s, VOIP
  ASSERT_TRUE(enc) << enc.error().message;
  EXPECT_EQ(enc->samples_per_frame(), 960);
  EXPECT_EQ(enc->pre_skip(), 312);  // libopus: 2.5 ms + 4 ms delay compensation at 48 kHz
  const Pcm x = Sine(1000, 48000);
  const auto packets = EncodeAll(*enc, x);
  ASSERT_EQ(packets.size(), 50u);
  auto dec = AudioDecoder::Create({});
  ASSERT_TRUE(dec);
  const Pcm y = DecodeAll(*dec, packets);
  ASSERT_EQ(y.size(), x.size());
  const int lag = enc->pre_skip();
  const double snr = SnrDb(x, y, lag, 4800, 48000);
  EXPECT_GT(snr, 10.0) << snr;
  // libopus 1.3.1 measures 12.2 dB at pre_skip and 15.7 dB at pre_skip - 1 (the decoded sine is
  // about half a sample early); no lag within 2 samples of pre_skip does better than 17 dB.
  double best = 0;
  for (int d = -2; d <= 2; ++d) best = std::max(best, SnrDb(x, y, lag + d, 4800, 48000));
  EXPECT_GT(best, 14.0) << best;
  const double ratio = Rms(y, 4800, 48000) / Rms(x, 4800 - 312, 48000 - 312);
  EXPECT_NEAR(ratio, 1.0, 0.12);  // within about 1 dB
  EXPECT_EQ(PeakHz(y, 4800, 48000, 950, 1050, 48000), 1000.0);
  std::printf(
      "1 kHz sine, 48 kHz mono 32 kbit/s VOIP: SNR %.1f dB (%.1f dB at the best lag), RMS ratio "
      "%.3f\n",
      snr, best, ratio);
}

TEST(AudioCodec, DecodedDelayIsPreSkip) {
  // The sync rule: decoded sample j of a packet is input sample j - pre_skip of that packet.
  for (const auto app : {OpusApplication::kVoip, OpusApplication::kAudio}) {
    AudioEncoderConfig c;
    c.application = app;
    c.bitrate_bps = 64000;
    auto enc = AudioEncoder::Create(c);
    ASSERT_TRUE(enc);
    const Pcm x = Chirp(24000);
    const auto packets = EncodeAll(*enc, x);
    auto dec = AudioDecoder::Create({});
    ASSERT_TRUE(dec);
    const Pcm y = DecodeAll(*dec, packets);
    int best_lag = -1;
    double best = -1e300;
    for (int lag = 0; lag < 960; ++lag) {
      double s = 0;
      for (std::size_t j = 2000; j < 20000; ++j) s += static_cast<double>(x[j - lag]) * y[j];
      if (s > best) best = s, best_lag = lag;
    }
    EXPECT_NEAR(best_lag, enc->pre_skip(), 2) << "application " << static_cast<int>(app);
    auto info = ParseAudioPayload(packets[3]);
    ASSERT_TRUE(info);
    EXPECT_EQ(info->pre_skip, enc->pre_skip());
    // 10 ms into a packet stamped 1 s, less the codec delay.
    EXPECT_EQ(DecodedSampleTimeNs(1'000'000'000, 48000, info->pre_skip, 480),
              1'000'000'000 + 10'000'000 - 6'500'000);
  }
}

TEST(AudioCodec, PacketSizesFollowTheBitrate) {
  const Pcm x = Sine(440, 96000);
  for (const int bps : {16000, 32000, 64000}) {
    for (const bool vbr : {false, true}) {
      AudioEncoderConfig c;
      c.bitrate_bps = bps;
      c.vbr = vbr;
      auto enc = AudioEncoder::Create(c);
      ASSERT_TRUE(enc);
      const auto packets = EncodeAll(*enc, x);
      const double expect = bps * 0.020 / 8.0;  // Opus bytes per 20 ms packet
      double total = 0;
      for (const auto& p : packets) {
        const double opus = static_cast<double>(p.size() - kAudioHeaderSize);
        total += opus;
        if (!vbr) {
          EXPECT_EQ(opus, expect);  // constant bitrate: exactly bitrate x duration
        }
      }
      const double mean = total / static_cast<double>(packets.size());
      EXPECT_GT(mean, 0.5 * expect) << bps << (vbr ? " vbr" : " cbr");
      EXPECT_LT(mean, 1.25 * expect) << bps << (vbr ? " vbr" : " cbr");
      std::printf("%d bit/s %s: mean %.1f Opus bytes per 20 ms (target %.0f)\n", bps,
                  vbr ? "VBR" : "CBR", mean, expect);
    }
  }
}

TEST(AudioCodec, FrameDurationsRatesAndStereo) {
  for (const int ms : {10, 20, 40, 60}) {
    for (const std::uint32_t rate : {8000u, 16000u, 48000u}) {
      AudioEncoderConfig c;
      c.frame_ms = ms;
      c.sample_rate = rate;
      c.channels = 2;
      c.bitrate_bps = 48000;
      c.application = OpusApplication::kAudio;
      auto enc = AudioEncoder::Create(c);
      ASSERT_TRUE(enc) << enc.error().message;
      const int spf = static_cast<int>(rate / 1000) * ms;
      ASSERT_EQ(enc->samples_per_frame(), spf);
      // Left 300 Hz, right 600 Hz, 0.36 s.
      const std::size_t n = static_cast<std::size_t>(rate) * 36 / 100;
      const Pcm l = Sine(300, n, rate), r = Sine(600, n, rate);
      Pcm x(2 * n);
      for (std::size_t i = 0; i < n; ++i) x[2 * i] = l[i], x[2 * i + 1] = r[i];
      const auto packets = EncodeAll(*enc, x);
      ASSERT_EQ(packets.size(), 360u / static_cast<unsigned>(ms));
      auto info = ParseAudioPayload(packets[0]);
      ASSERT_TRUE(info);
      EXPECT_EQ(info->samples_per_channel, spf);
      EXPECT_EQ(info->sample_rate, rate);
      EXPECT_EQ(info->channels, 2);
      auto dec = AudioDecoder::Create({rate, 2, 5});
      ASSERT_TRUE(dec);
      const Pcm y = DecodeAll(*dec, packets);
      ASSERT_EQ(y.size(), x.size());
      Pcm yl(n), yr(n);
      for (std::size_t i = 0; i < n; ++i) yl[i] = y[2 * i], yr[i] = y[2 * i + 1];
      const std::size_t from = n / 3;
      EXPECT_EQ(PeakHz(yl, from, n, 250, 650, rate, 5.0), 300.0) << ms << " ms " << rate;
      EXPECT_EQ(PeakHz(yr, from, n, 250, 650, rate, 5.0), 600.0) << ms << " ms " << rate;
    }
  }
}

TEST(AudioCodec, LostPacketsAreConcealedAndLaterOnesDecode) {
  auto enc = AudioEncoder::Create({});
  ASSERT_TRUE(enc);
  const Pcm x = Sine(1000, 48000);
  const auto packets = EncodeAll(*enc, x);
  auto dec = AudioDecoder::Create({});
  ASSERT_TRUE(dec);
  Pcm buf(dec->max_output_samples()), y;
  for (std::uint64_t k = 0; k < packets.size(); ++k) {
    if (k == 10 || k == 11) continue;  // two lost packets
    auto r = dec->Decode(k, packets[k], buf);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_FALSE(r->stale);
    if (k == 12) {
      EXPECT_EQ(r->lost, 2u);
      EXPECT_EQ(r->concealed_frames, 2);
      EXPECT_EQ(r->concealed_samples, 1920);
      EXPECT_EQ(r->samples_per_channel, 2880);
    } else {
      EXPECT_EQ(r->lost, 0u);
      EXPECT_EQ(r->samples_per_channel, 960);
    }
    y.insert(y.end(), buf.begin(), buf.begin() + r->samples_per_channel);
  }
  ASSERT_EQ(y.size(), x.size());  // the output keeps its length: the timeline stays in sync
  // Concealment continues the tone rather than leaving silence, and the stream recovers.
  EXPECT_GT(Rms(y, 10 * 960, 11 * 960), 0.1 * Rms(x, 0, 48000));
  EXPECT_GT(SnrDb(x, y, enc->pre_skip(), 16 * 960, 48000), 10.0);

  // A repeated or late packet is stale: nothing written, state unchanged.
  buf.assign(buf.size(), 7);
  auto stale = dec->Decode(20, packets[20], buf);
  ASSERT_TRUE(stale);
  EXPECT_TRUE(stale->stale);
  EXPECT_EQ(stale->samples_per_channel, 0);
  EXPECT_EQ(buf[0], 7);
  // Conceal() for a missed deadline uses up that sequence number.
  auto c = dec->Conceal(buf);
  ASSERT_TRUE(c);
  EXPECT_EQ(*c, 960);
  EXPECT_TRUE(dec->Decode(50, packets[0], buf)->stale);
  auto next = dec->Decode(51, packets[1], buf);
  ASSERT_TRUE(next);
  EXPECT_EQ(next->lost, 0u);
  // A long gap conceals at most max_concealed_frames and reports the rest.
  auto gap = dec->Decode(70, packets[2], buf);
  ASSERT_TRUE(gap);
  EXPECT_EQ(gap->lost, 18u);
  EXPECT_EQ(gap->concealed_frames, 5);
  EXPECT_EQ(gap->samples_per_channel, 6 * 960);
}

TEST(AudioCodec, ThroughTheWireTheSyncRulePlacesEverySample) {
  // The chirp source stamped from 3 s, encoded, framed as kAudio messages, split from a byte
  // stream and decoded with one message lost; each decoded sample, placed by DecodedSampleTimeNs,
  // must match what the source captured at that time (the chirp repeats only every 2 s, so a rule
  // off by any whole number of samples or packets shows).
  const std::int64_t t0 = 3'000'000'000;
  auto source = io::OpenAudioSource("tone:chirp", {.t_start_ns = t0});
  ASSERT_TRUE(source);
  auto encoder = AudioEncoder::Create({.sample_rate = (*source)->sample_rate(),
                                       .channels = (*source)->channels(),
                                       .bitrate_bps = 64000,
                                       .application = OpusApplication::kAudio});
  ASSERT_TRUE(encoder);
  io::AudioFrame frame;
  Packet payload(kMaxAudioPayloadBytes), bytes;
  Pcm captured;  // sample i was captured at t0 + i / 48 kHz
  MessageHeader h{.type = MessageType::kAudio, .stream_id = 7};
  for (int k = 0; k < 50; ++k) {
    ASSERT_TRUE((*source)->Next(frame));
    captured.insert(captured.end(), frame.samples.begin(), frame.samples.end());
    const std::size_t n = *encoder->Encode(frame.samples, payload);
    h.capture_time_ns = frame.t_capture_ns;
    if (k != 20) AppendMessage(h, std::span(payload.data(), n), bytes);  // message 20 is lost
    ++h.sequence;
  }
  StreamParser parser;
  parser.Feed(bytes);
  auto decoder = AudioDecoder::Create({});
  ASSERT_TRUE(decoder);
  Pcm pcm(decoder->max_output_samples());
  // SNR of the decoded samples against the captured ones at their rule time plus `offset_ns`.
  std::vector<std::pair<std::int64_t, std::int16_t>> placed;  // (capture time, decoded value)
  int messages = 0;
  for (;;) {
    auto r = parser.Next();
    ASSERT_TRUE(r) << r.error().message;
    if (!r->ready) break;
    ++messages;
    const MessageHeader& m = r->message.header;
    ASSERT_EQ(m.type, MessageType::kAudio);
    auto d = decoder->Decode(m.sequence, r->message.payload, pcm);
    ASSERT_TRUE(d) << d.error().message;
    EXPECT_EQ(d->lost, m.sequence == 21 ? 1u : 0u);
    if (m.sequence < 5 || (m.sequence >= 21 && m.sequence < 25)) continue;  // warm-up, recovery
    const int pre_skip = ParseAudioPayload(r->message.payload)->pre_skip;
    for (int j = d->concealed_samples; j < d->samples_per_channel; ++j) {
      placed.emplace_back(
          DecodedSampleTimeNs(m.capture_time_ns, 48000, pre_skip, j - d->concealed_samples),
          pcm[static_cast<std::size_t>(j)]);
    }
  }
  EXPECT_EQ(messages, 49);
  auto snr_at = [&](std::int64_t offset_ns) {
    double signal = 0, noise = 0;
    for (const auto& [t, v] : placed) {
      const std::int64_t i = (t + offset_ns - t0) * 48000 / 1'000'000'000;
      if (i < 0 || i >= static_cast<std::int64_t>(captured.size())) continue;
      const double ref = captured[static_cast<std::size_t>(i)];
      signal += ref * ref;
      noise += (v - ref) * (v - ref);
    }
    return 10.0 * std::log10(signal / noise);
  };
  const double snr = snr_at(0);
  EXPECT_GT(snr, 10.0) << snr;
  // The test can fail: the same samples placed one packet late, or without the pre_skip, do not
  // match.
  EXPECT_LT(snr_at(20'000'000), 3.0);
  EXPECT_LT(snr_at(6'500'000), 3.0);
  std::printf(
      "chirp -> wire -> decoder, placed by capture time: SNR %.1f dB (%.1f dB a packet "
      "late, %.1f dB without pre_skip)\n",
      snr, snr_at(20'000'000), snr_at(6'500'000));
}

TEST(AudioCodec, InbandFecRebuildsLostPacketsBetterThanConcealment) {
  // Speech-like input (the chirp), VOIP at 32 kbit/s, every fifth packet lost. With FEC for 10 %
  // loss in the stream, the lost frames rebuilt from the next packet's FEC data match the input
  // better than concealment alone (libopus 1.3.1: 3.9 dB SNR against 1.2 dB; 5.3 dB with no loss).
  // Without FEC in the stream, the FEC path falls back to concealment exactly.
  auto source = io::OpenAudioSource("tone:chirp");
  ASSERT_TRUE(source);
  Pcm x;
  io::AudioFrame frame;
  for (int k = 0; k < 100; ++k) {
    ASSERT_TRUE((*source)->Next(frame));
    x.insert(x.end(), frame.samples.begin(), frame.samples.end());
  }
  std::vector<std::size_t> drop;
  for (std::size_t k = 7; k < 100; k += 5) drop.push_back(k);
  for (const int loss_percent : {0, 10}) {
    auto enc = AudioEncoder::Create({.expected_loss_percent = loss_percent});
    ASSERT_TRUE(enc);
    const auto packets = EncodeAll(*enc, x);
    double snr[2];
    Pcm y[2];
    for (const bool fec : {false, true}) {
      auto dec = AudioDecoder::Create({.use_inband_fec = fec});
      ASSERT_TRUE(dec);
      y[fec] = DecodeAll(*dec, packets, drop);
      ASSERT_EQ(y[fec].size(), x.size());
      double signal = 0, noise = 0;
      for (const std::size_t k : drop) {
        for (std::size_t j = k * 960; j < (k + 1) * 960; ++j) {
          const double a = x[j - static_cast<std::size_t>(enc->pre_skip())];
          signal += a * a;
          noise += (a - y[fec][j]) * (a - y[fec][j]);
        }
      }
      snr[fec] = 10.0 * std::log10(signal / noise);
    }
    if (loss_percent == 0) {
      EXPECT_EQ(y[0], y[1]);
    } else {
      EXPECT_GT(snr[1], snr[0] + 2.0) << snr[0] << " " << snr[1];
      std::printf("lost packets of a chirp: %.1f dB SNR concealed, %.1f dB rebuilt from FEC\n",
                  snr[0], snr[1]);
    }
  }
}

Packet GoodPacket() {
  auto enc = AudioEncoder::Create({});
  Packet buf(kMaxAudioPayloadBytes);
  const Pcm x = Sine(1000, 960);
  const auto n = enc->Encode(x, buf);
  buf.resize(*n);
  return buf;
}

std::string ParseError(const Packet& p) {
  auto r = ParseAudioPayload(p);
  return r ? std::string("(parsed)") : r.error().message;
}

TEST(AudioCodec, MalformedPayloadsAreRefusedByName) {
  const Packet good = GoodPacket();
  ASSERT_TRUE(ParseAudioPayload(good));
  auto with = [&](std::size_t at, std::uint8_t v) {
    Packet p = good;
    p[at] = v;
    return p;
  };
  EXPECT_EQ(ParseError(Packet(good.begin(), good.begin() + 8)),
            "audio payload: 8 bytes, needs an 8-byte header and 1+ Opus bytes");
  EXPECT_EQ(ParseError({}), "audio payload: 0 bytes, needs an 8-byte header and 1+ Opus bytes");
  EXPECT_EQ(ParseError(with(0, 2)), "audio payload: version 2 is not 1");
  EXPECT_EQ(ParseAudioPayload(with(0, 2)).error().code, ErrorCode::kUnsupported);
  EXPECT_EQ(ParseError(with(1, 5)), "audio payload: sample rate code 5 is not 0 .. 4");
  EXPECT_EQ(ParseError(with(2, 0)), "audio payload: channels 0 is not 1 or 2");
  EXPECT_EQ(ParseError(with(2, 3)), "audio payload: channels 3 is not 1 or 2");
  EXPECT_EQ(ParseError(with(3, 0x80)), "audio payload: flags 0x80 are not 0");
  EXPECT_EQ(ParseError(with(4, 0xC1)),  // 961 samples
            "audio payload: samples per channel 961 is not 10, 20, 40 or 60 ms at 48000 Hz");
  Packet half = good;
  half[4] = 0xE0, half[5] = 0x01;  // 480: a valid 10 ms, but the Opus packet holds 20 ms
  EXPECT_EQ(ParseError(half),
            "audio payload: samples per channel 480 but the Opus packet holds 960");
  Packet skip = good;
  skip[6] = 0xC0, skip[7] = 0x03;  // 960
  EXPECT_EQ(ParseError(skip),
            "audio payload: pre_skip 960 is not below 20 ms (960 samples) at 48000 Hz");
  // A code-3 TOC (several frames) whose frame count byte says 0 frames.
  Packet bad_opus = good;
  bad_opus.resize(10);
  bad_opus[8] = static_cast<std::uint8_t>((good[8] & 0xFC) | 3);
  bad_opus[9] = 0;
  EXPECT_EQ(ParseError(bad_opus),
            "audio payload: Opus packet of 2 bytes is malformed (corrupted stream)");
  Packet stereo = good;
  stereo[8] |= 0x04;  // the TOC's stereo bit
  EXPECT_EQ(ParseError(stereo), "audio payload: channels 1 but the Opus packet is stereo");
  Packet huge = good;
  huge.resize(kAudioHeaderSize + kMaxOpusPacketBytes + 1);
  EXPECT_EQ(ParseError(huge), "audio payload: Opus packet of 4001 bytes exceeds 4000");

  // The decoder refuses them too, and another rate or channel count, without losing its place.
  auto dec = AudioDecoder::Create({});
  ASSERT_TRUE(dec);
  Pcm buf(dec->max_output_samples());
  ASSERT_TRUE(dec->Decode(0, good, buf));
  EXPECT_FALSE(dec->Decode(1, with(0, 9), buf));
  auto mono16 = AudioDecoder::Create({16000, 1, 5});
  ASSERT_TRUE(mono16);
  auto wrong = mono16->Decode(0, good, buf);
  ASSERT_FALSE(wrong);
  EXPECT_EQ(wrong.error().message,
            "audio payload: 48000 Hz, 1 channel(s), but the decoder is 16000 Hz, 1 channel(s)");
  Pcm tiny(100);
  EXPECT_EQ(dec->Decode(1, good, tiny).error().message,
            "audio decoder: output of 100 samples, 960 needed");
  auto after = dec->Decode(1, good, buf);
  ASSERT_TRUE(after);
  EXPECT_EQ(after->lost, 0u);  // the refused packets did not count as received
}

TEST(AudioCodec, ConfigErrorsNameTheField) {
  auto msg = [](AudioEncoderConfig c) { return AudioEncoder::Create(c).error().message; };
  AudioEncoderConfig c;
  c.sample_rate = 44100;
  EXPECT_EQ(msg(c), "audio encoder: sample_rate 44100 is not 8000, 12000, 16000, 24000 or 48000");
  c = {};
  c.channels = 3;
  EXPECT_EQ(msg(c), "audio encoder: channels 3 is not 1 or 2");
  c = {};
  c.frame_ms = 30;
  EXPECT_EQ(msg(c), "audio encoder: frame_ms 30 is not 10, 20, 40 or 60");
  c = {};
  c.bitrate_bps = 1000;
  EXPECT_EQ(msg(c), "audio encoder: bitrate_bps 1000 is not 6000 .. 510000");
  auto enc = AudioEncoder::Create({});
  ASSERT_TRUE(enc);
  Packet out(kMaxAudioPayloadBytes);
  EXPECT_EQ(enc->Encode(Pcm(959), out).error().message,
            "audio encoder: 959 samples, a 20 ms frame is 960");
  // A smaller buffer caps the packet (Opus codes it coarser); below 10 bytes it is refused.
  Packet small(kAudioHeaderSize + 3);
  auto capped = enc->Encode(Sine(1000, 960), small);
  ASSERT_TRUE(capped) << capped.error().message;
  EXPECT_LE(*capped, small.size());
  EXPECT_TRUE(ParseAudioPayload(std::span<const std::uint8_t>(small.data(), *capped)));
  Packet tiny(kAudioHeaderSize + 1);
  EXPECT_EQ(enc->Encode(Sine(1000, 960), tiny).error().message,
            "audio encoder: output buffer of 9 bytes is too small (10 at least)");
  EXPECT_EQ(AudioDecoder::Create({48000, 0, 5}).error().message,
            "audio decoder: channels 0 is not 1 or 2");
}

}  // namespace
}  // namespace telemesh::codec
