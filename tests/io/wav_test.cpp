// WAV round trips and hand-built files (24-bit, 32-bit, float, extensible, unknown chunks), every
// kind of malformed header, and the audio sources (tones, WAV files, ALSA names) with their stamps.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "telemesh/io/audio_source.hpp"
#include "telemesh/io/wav.hpp"

namespace telemesh::io {
namespace {

using Bytes = std::vector<std::uint8_t>;

void Put16(Bytes& b, std::uint32_t v) {
  b.push_back(static_cast<std::uint8_t>(v));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}
void Put32(Bytes& b, std::uint32_t v) {
  Put16(b, v & 0xFFFF);
  Put16(b, v >> 16);
}
void PutId(Bytes& b, const char* id) { b.insert(b.end(), id, id + 4); }

// A WAV built by hand, independent of EncodeWav: RIFF header, the given chunks in order, RIFF size
// computed unless `riff_size` is given.
struct Chunk {
  std::string id;
  Bytes body;
  std::int64_t size = -1;  // the size field; -1 = body.size()
};
Bytes Riff(const std::vector<Chunk>& chunks, std::int64_t riff_size = -1) {
  Bytes b;
  PutId(b, "RIFF");
  Put32(b, 0);
  PutId(b, "WAVE");
  for (const Chunk& c : chunks) {
    PutId(b, c.id.c_str());
    Put32(b, static_cast<std::uint32_t>(c.size >= 0 ? c.size
                                                    : static_cast<std::int64_t>(c.body.size())));
    b.insert(b.end(), c.body.begin(), c.body.end());
    if (c.body.size() % 2) b.push_back(0);
  }
  const std::uint32_t rs = static_cast<std::uint32_t>(
      riff_size >= 0 ? riff_size : static_cast<std::int64_t>(b.size()) - 8);
  std::memcpy(b.data() + 4, &rs, 4);  // the test machines are little-endian, as RIFF is
  return b;
}
Bytes Fmt(std::uint16_t tag, std::uint16_t channels, std::uint32_t rate, std::uint16_t bits,
          std::int32_t block_align = -1) {
  Bytes b;
  Put16(b, tag);
  Put16(b, channels);
  Put32(b, rate);
  const std::uint32_t align =
      block_align >= 0 ? static_cast<std::uint32_t>(block_align) : channels * (bits / 8u);
  Put32(b, rate * align);
  Put16(b, align);
  Put16(b, bits);
  return b;
}
Bytes FmtExtensible(std::uint16_t sub_tag, std::uint16_t channels, std::uint32_t rate,
                    std::uint16_t bits, std::uint16_t valid_bits) {
  Bytes b = Fmt(0xFFFE, channels, rate, bits);
  Put16(b, 22);
  Put16(b, valid_bits);
  Put32(b, 0x4);  // front centre
  Put16(b, sub_tag);
  const std::uint8_t tail[14] = {0,    0,    0x00, 0x00, 0x10, 0x00, 0x80,
                                 0x00, 0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71};
  b.insert(b.end(), tail, tail + 14);
  return b;
}

std::string ErrorOf(std::span<const std::uint8_t> bytes) {
  auto r = DecodeWav(bytes);
  return r ? std::string("(decoded)") : r.error().message;
}

std::vector<std::int16_t> Ramp(std::size_t n) {
  std::vector<std::int16_t> s(n);
  for (std::size_t i = 0; i < n; ++i)
    s[i] = static_cast<std::int16_t>(static_cast<std::int64_t>(i * 2654435761u % 65536) - 32768);
  s[0] = -32768;
  s[n - 1] = 32767;
  return s;
}

TEST(Wav, RoundTripIsExactForEveryChannelCount) {
  for (const int channels : {1, 2, 3, 8}) {
    const auto samples = Ramp(static_cast<std::size_t>(channels) * 1001);
    auto bytes = EncodeWav(samples, 16000, channels);
    ASSERT_TRUE(bytes) << bytes.error().message;
    EXPECT_EQ(bytes->size(), (channels > 2 ? 68u : 44u) + samples.size() * 2);
    auto back = DecodeWav(*bytes);
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->sample_rate, 16000u);
    EXPECT_EQ(back->channels, channels);
    EXPECT_EQ(back->frames(), 1001);
    EXPECT_EQ(back->samples, samples);
    auto info = ParseWavHeader(*bytes);
    ASSERT_TRUE(info);
    EXPECT_EQ(info->extensible, channels > 2);
  }
}

TEST(Wav, FileRoundTripAndErrorsNameTheFile) {
  const auto dir = std::filesystem::temp_directory_path() / "telemesh_wav_test";
  std::filesystem::create_directories(dir);
  const auto samples = Ramp(480);
  ASSERT_TRUE(WriteWav(dir / "a.wav", samples, 48000, 1));
  auto back = ReadWav(dir / "a.wav");
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->samples, samples);
  const Bytes junk = {'R', 'I', 'F', 'F', 1, 2};
  FILE* f = std::fopen((dir / "bad.wav").c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fwrite(junk.data(), 1, junk.size(), f);
  std::fclose(f);
  auto bad = ReadWav(dir / "bad.wav");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("bad.wav: WAV file of 6 bytes"), std::string::npos)
      << bad.error().message;
  std::filesystem::remove_all(dir);
}

TEST(Wav, Reads24BitIntegers) {
  // Values chosen to test rounding (x / 256 to nearest, ties away from zero) and the clamp.
  const std::int32_t values[] = {0, 256, -256, 128, -128, 127, 8388607, -8388608, 1000000};
  const std::int16_t expect16[] = {0, 1, -1, 1, -1, 0, 32767, -32768, 3906};
  Bytes data;
  for (const std::int32_t v : values) {
    const auto u = static_cast<std::uint32_t>(v);
    data.push_back(static_cast<std::uint8_t>(u));
    data.push_back(static_cast<std::uint8_t>(u >> 8));
    data.push_back(static_cast<std::uint8_t>(u >> 16));
  }
  // Nine 3-byte samples: 27 bytes, an odd chunk with its pad byte.
  const Bytes wav = Riff({{"fmt ", Fmt(1, 1, 24000, 24)}, {"data", data}});
  auto a = DecodeWav(wav);
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_EQ(a->stored_as, WavSampleFormat::kInt24);
  ASSERT_EQ(a->samples.size(), 9u);
  for (int i = 0; i < 9; ++i) EXPECT_EQ(a->samples[static_cast<std::size_t>(i)], expect16[i]) << i;
  auto f = DecodeWavFloat(wav);
  ASSERT_TRUE(f);
  for (int i = 0; i < 9; ++i)
    EXPECT_EQ(f->samples[static_cast<std::size_t>(i)], static_cast<float>(values[i]) / 8388608.0f);
}

TEST(Wav, Reads32BitIntegersAndFloatsPlainAndExtensible) {
  Bytes ints;
  for (const std::int32_t v : {65536, -65536, 32768, 2147483647})
    Put32(ints, static_cast<std::uint32_t>(v));
  auto a = DecodeWav(Riff({{"fmt ", Fmt(1, 2, 48000, 32)}, {"data", ints}}));
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_EQ(a->channels, 2);
  EXPECT_EQ(a->samples, (std::vector<std::int16_t>{1, -1, 1, 32767}));

  const float fl[] = {0.5f, -1.0f, 1.0f, 1.5f, -0.25f, 3.0e-5f};
  Bytes floats(sizeof(fl));
  std::memcpy(floats.data(), fl, sizeof(fl));
  const std::vector<std::int16_t> expect = {16384, -32768, 32767, 32767, -8192, 1};
  for (const bool extensible : {false, true}) {
    const Bytes fmt_body = extensible ? FmtExtensible(3, 1, 48000, 32, 32) : Fmt(3, 1, 48000, 32);
    const Bytes wav = Riff({{"fmt ", fmt_body}, {"fact", {6, 0, 0, 0}}, {"data", floats}});
    auto b = DecodeWav(wav);
    ASSERT_TRUE(b) << b.error().message;
    EXPECT_EQ(b->stored_as, WavSampleFormat::kFloat32);
    EXPECT_EQ(b->samples, expect);
    auto f = DecodeWavFloat(wav);
    ASSERT_TRUE(f);
    EXPECT_EQ(f->samples, std::vector<float>(fl, fl + 6));  // copied bit for bit
    EXPECT_EQ(ParseWavHeader(wav)->extensible, extensible);
  }
  // int16 -> float -> int16 is exact.
  const auto ramp = Ramp(4096);
  Bytes as_float;
  for (const std::int16_t s : ramp) {
    const float v = static_cast<float>(s) / 32768.0f;
    std::uint32_t u;
    std::memcpy(&u, &v, 4);
    Put32(as_float, u);
  }
  auto c = DecodeWav(Riff({{"fmt ", Fmt(3, 1, 8000, 32)}, {"data", as_float}}));
  ASSERT_TRUE(c);
  EXPECT_EQ(c->samples, ramp);
}

TEST(Wav, SkipsUnknownAndOddSizedChunks) {
  Bytes data;
  for (const int v : {1, -2, 3}) Put16(data, static_cast<std::uint16_t>(v));
  const Bytes wav = Riff({{"LIST", {'I', 'N', 'F', 'O', 'x'}},  // odd size, padded
                          {"fmt ", Fmt(1, 1, 8000, 16)},
                          {"junk", Bytes(7, 0xEE)},
                          {"data", data},
                          {"cue ", Bytes(4, 0)}});
  auto a = DecodeWav(wav);
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_EQ(a->samples, (std::vector<std::int16_t>{1, -2, 3}));
  // Bytes beyond the RIFF size are ignored.
  Bytes longer = wav;
  longer.insert(longer.end(), 5, 0xAB);
  EXPECT_TRUE(DecodeWav(longer));
}

TEST(Wav, EveryTruncationIsRejected) {
  Bytes data;
  for (int i = 0; i < 50; ++i) Put16(data, static_cast<std::uint32_t>(i * 100));
  const Bytes wav = Riff({{"fmt ", Fmt(1, 2, 16000, 16)}, {"data", data}, {"LIST", Bytes(6, 1)}});
  ASSERT_TRUE(DecodeWav(wav));
  for (std::size_t n = 0; n < wav.size(); ++n) {
    auto r = DecodeWav(std::span<const std::uint8_t>(wav.data(), n));
    ASSERT_FALSE(r) << "prefix of " << n << " bytes decoded";
    EXPECT_EQ(r.error().code, ErrorCode::kCorrupt) << n;
  }
  EXPECT_EQ(ErrorOf(std::span<const std::uint8_t>(wav.data(), 7)),
            "WAV file of 7 bytes is shorter than its 12-byte RIFF header");
  EXPECT_EQ(ErrorOf(std::span<const std::uint8_t>(wav.data(), 100)),
            "RIFF size 150 needs 158 bytes, the file has 100 (truncated)");
}

TEST(Wav, BadSizesAndFieldsAreNamed) {
  const Bytes pcm = Fmt(1, 1, 8000, 16);
  const Bytes four = {1, 0, 2, 0};
  // A chunk size beyond the file.
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", pcm, 0xFFFFFFF0}, {"data", four}})),
            "fmt  chunk at byte 12: size 4294967280 exceeds the 28 bytes left");
  // 10^9 samples declared in a small file: the RIFF size says so too, or only the data chunk.
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", pcm}, {"data", four, 2'000'000'000}}, 2'000'000'036)),
            "RIFF size 2000000036 needs 2000000044 bytes, the file has 48 (truncated)");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", pcm}, {"data", four, 2'000'000'000}})),
            "data chunk at byte 36: size 2000000000 exceeds the 4 bytes left");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Fmt(1, 0, 8000, 16, 2)}, {"data", four}})),
            "fmt chunk: channels 0 is not 1 .. 8");
  EXPECT_EQ(DecodeWav(Riff({{"fmt ", Fmt(1, 0, 8000, 16, 2)}, {"data", four}})).error().code,
            ErrorCode::kOutOfRange);
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Fmt(1, 9, 8000, 16)}, {"data", four}})),
            "fmt chunk: channels 9 is not 1 .. 8");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Fmt(1, 1, 0, 16)}, {"data", four}})),
            "fmt chunk: sample rate 0 is not 1 .. 768000 Hz");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Fmt(1, 2, 8000, 16, 2)}, {"data", four}})),
            "fmt chunk: block align 2 is not channels 2 x 2 bytes = 4");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Fmt(1, 1, 8000, 8)}, {"data", four}})),
            "fmt chunk: format 0x0001 with 8 bits per sample (telemesh reads PCM 16/24/32-bit and "
            "32-bit float)");
  EXPECT_EQ(DecodeWav(Riff({{"fmt ", Fmt(6, 1, 8000, 8)}, {"data", four}})).error().code,
            ErrorCode::kUnsupported);
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Bytes(14, 0)}, {"data", four}})),
            "fmt chunk: size 14 is below 16 bytes");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", pcm}, {"data", {1, 0, 2}}})),
            "data chunk: size 3 is not a whole number of 2-byte frames");
  EXPECT_EQ(ErrorOf(Riff({{"data", four}, {"fmt ", pcm}})),
            "data chunk comes before the fmt chunk");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", pcm}, {"fmt ", pcm}, {"data", four}})),
            "second fmt chunk at byte 36");
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", pcm}})), "WAV has no data chunk");
  EXPECT_EQ(ErrorOf(Riff({{"LIST", four}})), "WAV has no fmt chunk");
  EXPECT_EQ(ErrorOf(Riff({}, 2)), "RIFF size 2 is below 4");
  Bytes not_wave = Riff({{"fmt ", pcm}, {"data", four}});
  std::memcpy(not_wave.data() + 8, "AVI ", 4);
  EXPECT_EQ(ErrorOf(not_wave), "RIFF form type 'AVI ' is not 'WAVE'");
  std::memcpy(not_wave.data(), "RIFX", 4);
  EXPECT_EQ(ErrorOf(not_wave), "WAV: RIFX files are not supported");
  // Extensible: short, bad cbSize, bad GUID, valid bits above the container.
  Bytes ext = FmtExtensible(1, 1, 8000, 16, 16);
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Bytes(ext.begin(), ext.begin() + 30)}, {"data", four}})),
            "fmt chunk: WAVE_FORMAT_EXTENSIBLE needs 40 bytes, has 30");
  Bytes ext_bits = ext;
  ext_bits[18] = 20;
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", ext_bits}, {"data", four}})),
            "fmt chunk: wValidBitsPerSample 20 exceeds wBitsPerSample 16");
  Bytes ext_cb = ext;
  ext_cb[16] = 4;
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", ext_cb}, {"data", four}})),
            "fmt chunk: WAVE_FORMAT_EXTENSIBLE cbSize 4 is below 22");
  Bytes ext_guid = ext;
  ext_guid[39] = 0;
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", ext_guid}, {"data", four}})),
            "fmt chunk: SubFormat is not a KSDATAFORMAT_SUBTYPE GUID");
  // A NaN sample.
  Bytes nan(8, 0);
  const float v[2] = {0.0f, std::nanf("")};
  std::memcpy(nan.data(), v, 8);
  EXPECT_EQ(ErrorOf(Riff({{"fmt ", Fmt(3, 2, 8000, 32)}, {"data", nan}})),
            "data chunk: sample 1 (frame 0, channel 1) is not finite");
}

TEST(Wav, EncoderChecksItsArguments) {
  const std::vector<std::int16_t> s(6, 0);
  EXPECT_EQ(EncodeWav(s, 48000, 0).error().message, "WAV: channels 0 is not 1 .. 8");
  EXPECT_EQ(EncodeWav(s, 48000, 4).error().message,
            "WAV: 6 samples are not a whole number of 4-channel frames");
  EXPECT_EQ(EncodeWav(s, 0, 1).error().message, "WAV: sample rate 0 is not 1 .. 768000 Hz");
}

// The amplitude of `hz` in `x` (Goertzel's algorithm, one DFT bin), relative to full scale.
double ToneAmplitude(std::span<const std::int16_t> x, double hz, double rate) {
  const double w = 2.0 * std::numbers::pi * hz / rate;
  double s1 = 0, s2 = 0;
  for (const std::int16_t v : x) {
    const double s = static_cast<double>(v) + 2.0 * std::cos(w) * s1 - s2;
    s2 = s1;
    s1 = s;
  }
  const double power = s1 * s1 + s2 * s2 - 2.0 * std::cos(w) * s1 * s2;
  return 2.0 * std::sqrt(power) / static_cast<double>(x.size()) / 32768.0;
}

TEST(AudioSource, ToneFramesAreStampedExactlyOneFrameApart) {
  AudioSourceOptions o;
  o.t_start_ns = 5'000'000'000;
  auto src = OpenAudioSource("tone:440", o);
  ASSERT_TRUE(src) << src.error().message;
  EXPECT_EQ((*src)->Describe(), "tone 440 Hz, 48000 Hz mono");
  EXPECT_EQ((*src)->samples_per_frame(), 960);
  AudioFrame f;
  std::vector<std::int16_t> all;
  const std::int16_t* buffer = nullptr;
  for (int k = 0; k < 50; ++k) {
    auto r = (*src)->Next(f);
    ASSERT_TRUE(r && *r);
    EXPECT_EQ(f.index, k);
    EXPECT_EQ(f.t_capture_ns, 5'000'000'000 + k * 20'000'000);
    EXPECT_EQ(f.samples_per_channel, 960);
    ASSERT_EQ(f.samples.size(), 960u);
    if (k == 1) buffer = f.samples.data();
    if (k > 1) {
      EXPECT_EQ(f.samples.data(), buffer);  // the buffer is reused, not reallocated
    }
    all.insert(all.end(), f.samples.begin(), f.samples.end());
  }
  // One second of a 440 Hz sine of amplitude 0.25, nothing at 400 Hz.
  EXPECT_NEAR(ToneAmplitude(all, 440, 48000), 0.25, 0.002);
  EXPECT_LT(ToneAmplitude(all, 400, 48000), 0.002);
}

TEST(AudioSource, ToneOptionsAndChirp) {
  AudioSourceOptions o;
  o.sample_rate = 16000;
  o.channels = 2;
  o.frame_ms = 10;
  auto src = OpenAudioSource("tone:1000", o);
  ASSERT_TRUE(src) << src.error().message;
  AudioFrame f;
  ASSERT_TRUE((*src)->Next(f));
  ASSERT_EQ(f.samples.size(), 320u);
  for (std::size_t i = 0; i < 160; ++i) EXPECT_EQ(f.samples[2 * i], f.samples[2 * i + 1]);
  auto chirp = OpenAudioSource("tone:chirp");
  ASSERT_TRUE(chirp);
  EXPECT_EQ((*chirp)->Describe(), "tone chirp, 48000 Hz mono");
  double peak = 0;
  for (int k = 0; k < 100; ++k) {  // 2 s, one period
    ASSERT_TRUE((*chirp)->Next(f));
    for (const std::int16_t s : f.samples) peak = std::max(peak, std::abs(static_cast<double>(s)));
  }
  EXPECT_GT(peak, 0.3 * 32767);
  EXPECT_LT(peak, 0.46 * 32767);
}

TEST(AudioSource, BadNamesAndOptionsAreNamed) {
  auto msg = [](std::string_view name, AudioSourceOptions o = {}) {
    auto r = OpenAudioSource(name, o);
    return r ? std::string("(opened)") : r.error().message;
  };
  EXPECT_EQ(msg("tone:abc"),
            "tone:abc: 'abc' is not 'chirp' or a frequency from 1 Hz to below 24000 Hz");
  EXPECT_EQ(msg("tone:24000"),
            "tone:24000: '24000' is not 'chirp' or a frequency from 1 Hz to below 24000 Hz");
  AudioSourceOptions o;
  o.frame_ms = 25;
  EXPECT_EQ(msg("tone:440", o), "audio frame_ms 25 is not 10, 20, 40 or 60");
  o = {};
  o.sample_rate = 44100;
  EXPECT_EQ(msg("tone:440", o),
            "tone:440: sample rate 44100 Hz is not one Opus takes (8000, 12000, 16000, 24000 or "
            "48000)");
  EXPECT_EQ(OpenAudioSource("/nonexistent/x.wav").error().code, ErrorCode::kNotFound);
  auto alsa = OpenAudioSource("alsa:telemesh_no_such_device");
  ASSERT_FALSE(alsa);
  // With ALSA in the build the device is not found; without it the build says it has none.
  const std::string& m = alsa.error().message;
  EXPECT_TRUE(m.starts_with("alsa:telemesh_no_such_device: cannot open the capture device: ") ||
              m == "alsa:telemesh_no_such_device: this build has no ALSA (it needs libasound2-dev)")
      << m;
}

TEST(AudioSource, AlsaNullDeviceStampsOnTheMonotonicClock) {
  // ALSA's "null" device (defined in alsa-lib's own configuration) captures silence at once.
  auto src = OpenAudioSource("alsa:null");
  if (!src) GTEST_SKIP() << src.error().message;
  EXPECT_EQ((*src)->Describe(), "alsa:null (48000 Hz mono)");
  AudioFrame f;
  std::int64_t last = 0;
  for (int k = 0; k < 5; ++k) {
    auto r = (*src)->Next(f);
    ASSERT_TRUE(r && *r);
    EXPECT_EQ(f.samples.size(), 960u);
    EXPECT_GT(f.t_capture_ns, last);
    last = f.t_capture_ns;
  }
  const std::int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                               std::chrono::steady_clock::now().time_since_epoch())
                               .count();
  EXPECT_LE(last, now);  // the first sample of a frame was captured before it was read
  EXPECT_GT(last, now - 1'000'000'000);
}

TEST(AudioSource, WavFileFramesPadLoopAndRefuseOtherRates) {
  const auto dir = std::filesystem::temp_directory_path() / "telemesh_audio_source_test";
  std::filesystem::create_directories(dir);
  const auto samples = Ramp(2 * 1234);  // 1234 stereo frames at 16 kHz
  ASSERT_TRUE(WriteWav(dir / "s.wav", samples, 16000, 2));
  AudioSourceOptions o;
  o.frame_ms = 10;
  o.t_start_ns = 7;
  auto src = OpenAudioSource((dir / "s.wav").string(), o);
  ASSERT_TRUE(src) << src.error().message;
  EXPECT_EQ((*src)->samples_per_frame(), 160);
  EXPECT_EQ((*src)->channels(), 2);
  AudioFrame f;
  std::vector<std::int16_t> all;
  int frames = 0;
  for (;;) {
    auto r = (*src)->Next(f);
    ASSERT_TRUE(r) << r.error().message;
    if (!*r) break;
    EXPECT_EQ(f.t_capture_ns, 7 + frames * 10'000'000);
    all.insert(all.end(), f.samples.begin(), f.samples.end());
    ++frames;
  }
  EXPECT_EQ(frames, 8);  // ceil(1234 / 160)
  ASSERT_EQ(all.size(), 8u * 320);
  EXPECT_TRUE(std::equal(samples.begin(), samples.end(), all.begin()));
  for (std::size_t i = samples.size(); i < all.size(); ++i) EXPECT_EQ(all[i], 0);  // padding

  o.loop = true;
  auto looped = OpenAudioSource((dir / "s.wav").string(), o);
  ASSERT_TRUE(looped);
  for (int k = 0; k < 9; ++k) ASSERT_TRUE((*looped)->Next(f) && f.index == k);
  EXPECT_EQ(f.t_capture_ns, 7 + 8 * 10'000'000);
  EXPECT_EQ(f.samples[0], samples[0]);  // the ninth frame starts the file again

  ASSERT_TRUE(WriteWav(dir / "cd.wav", samples, 44100, 2));
  AudioSourceOptions no_resample;
  no_resample.resample = false;
  auto cd = OpenAudioSource((dir / "cd.wav").string(), no_resample);
  ASSERT_FALSE(cd);
  EXPECT_EQ(cd.error().code, ErrorCode::kUnsupported);
  EXPECT_NE(cd.error().message.find("cd.wav: sample rate 44100 Hz is not one Opus takes"),
            std::string::npos)
      << cd.error().message;
  std::filesystem::remove_all(dir);
}

// Opens a WAV of `x` (mono, `rate`) through the source, resampled to 48 kHz; returns the samples.
std::vector<std::int16_t> ResampledThroughSource(const std::vector<std::int16_t>& x,
                                                 std::uint32_t rate, std::string* describe) {
  const auto path = std::filesystem::temp_directory_path() / "telemesh_resample_test.wav";
  EXPECT_TRUE(WriteWav(path, x, rate, 1));
  auto src = OpenAudioSource(path.string());
  EXPECT_TRUE(src) << src.error().message;
  std::vector<std::int16_t> all;
  if (!src) return all;
  EXPECT_EQ((*src)->sample_rate(), 48000u);
  *describe = (*src)->Describe();
  AudioFrame f;
  while ((*src)->Next(f).value_or(false)) all.insert(all.end(), f.samples.begin(), f.samples.end());
  std::filesystem::remove(path);
  return all;
}

std::vector<std::int16_t> SineAt(double hz, double rate, std::size_t n, double amplitude) {
  std::vector<std::int16_t> x(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = static_cast<std::int16_t>(
        std::lround(amplitude * 32767.0 *
                    std::sin(2.0 * std::numbers::pi * hz * static_cast<double>(i) / rate)));
  }
  return x;
}

TEST(AudioSource, WavAtOtherRatesIsResampledFaithfully) {
  for (const std::uint32_t rate : {44100u, 96000u, 11025u}) {
    // 0.5 s of a 1 kHz sine; the output must be that sine sampled at 48 kHz, from the same origin.
    const std::size_t n = rate / 2;
    std::string describe;
    const auto y = ResampledThroughSource(SineAt(1000, rate, n, 0.5), rate, &describe);
    EXPECT_NE(describe.find(fmt::format("({} Hz resampled to 48000 Hz mono, 0.50 s)", rate)),
              std::string::npos)
        << describe;
    ASSERT_GE(y.size(), 24000u);  // whole 20 ms frames, the last one padded
    const auto ideal = SineAt(1000, 48000, 24000, 0.5);
    double signal = 0, noise = 0;
    for (std::size_t i = 1000; i < 23000;
         ++i) {  // away from the ends, where the filter lacks input
      signal += static_cast<double>(ideal[i]) * ideal[i];
      noise += (static_cast<double>(y[i]) - ideal[i]) * (static_cast<double>(y[i]) - ideal[i]);
    }
    const double snr_db = 10.0 * std::log10(signal / noise);
    EXPECT_GT(snr_db, 60.0) << rate;
    std::printf("1 kHz sine, %u Hz -> 48000 Hz: SNR %.1f dB\n", rate, snr_db);
  }
  // Downsampling removes what 48 kHz cannot hold: a 30 kHz tone at 96 kHz must not alias to 18 kHz.
  std::string describe;
  const auto y = ResampledThroughSource(SineAt(30000, 96000, 48000, 0.5), 96000, &describe);
  ASSERT_GE(y.size(), 24000u);
  const double alias =
      ToneAmplitude(std::span<const std::int16_t>(y).subspan(1000, 22000), 18000, 48000);
  EXPECT_LT(alias, 0.5 * 0.001) << alias;  // more than 60 dB down
  // The passband reaches high voice harmonics: 15 kHz at 44.1 kHz keeps its amplitude within 1 %.
  const auto high = ResampledThroughSource(SineAt(15000, 44100, 22050, 0.5), 44100, &describe);
  ASSERT_GE(high.size(), 24000u);
  const double kept =
      ToneAmplitude(std::span<const std::int16_t>(high).subspan(1000, 22000), 15000, 48000);
  EXPECT_NEAR(kept, 0.5, 0.005) << kept;
  std::printf(
      "30 kHz at 96 kHz aliased to 18 kHz: amplitude %.2g; 15 kHz at 44.1 kHz: %.4f of 0.5\n",
      alias, kept);
}

TEST(AudioSource, RealtimePacingWaitsForEachFrame) {
  AudioSourceOptions o;
  o.frame_ms = 10;
  o.realtime = true;
  auto src = OpenAudioSource("tone:440", o);
  ASSERT_TRUE(src);
  AudioFrame f;
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < 5; ++k) ASSERT_TRUE((*src)->Next(f));
  const auto elapsed = std::chrono::steady_clock::now() - t0;
  EXPECT_GE(elapsed, std::chrono::milliseconds(50));  // frame k is due (k + 1) x 10 ms after start
}

}  // namespace
}  // namespace telemesh::io
