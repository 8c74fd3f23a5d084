#include "telemesh/io/audio_source.hpp"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <numbers>
#include <numeric>
#include <span>
#include <thread>

#include <fmt/format.h>

#ifdef TELEMESH_HAVE_ALSA
#include <alsa/asoundlib.h>
#endif

#include "telemesh/io/wav.hpp"

namespace telemesh::io {
namespace {

using Clock = std::chrono::steady_clock;
constexpr std::int64_t kNsPerMs = 1'000'000;

Status CheckOptions(const AudioSourceOptions& o) {
  if (o.frame_ms != 10 && o.frame_ms != 20 && o.frame_ms != 40 && o.frame_ms != 60) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("audio frame_ms {} is not 10, 20, 40 or 60", o.frame_ms));
  }
  if (o.channels < 1 || o.channels > 8) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("audio channels {} is not 1 .. 8", o.channels));
  }
  return {};
}

Status CheckRate(std::uint32_t rate, std::string_view what) {
  if (IsOpusSampleRate(rate)) return {};
  return MakeError(ErrorCode::kUnsupported,
                   fmt::format("{}: sample rate {} Hz is not one Opus takes (8000, 12000, 16000, "
                               "24000 or 48000)",
                               what, rate));
}

std::string ChannelText(int channels) {
  return channels == 1 ? "mono" : channels == 2 ? "stereo" : fmt::format("{} channels", channels);
}

// Shapes a frame buffer (no allocation once it has been this size) and stamps it.
void StartFrame(AudioFrame& out, std::int64_t index, std::int64_t t_ns, std::uint32_t rate,
                int channels, int spf) {
  out.index = index;
  out.t_capture_ns = t_ns;
  out.sample_rate = rate;
  out.channels = channels;
  out.samples_per_channel = spf;
  out.samples.resize(static_cast<std::size_t>(spf) * static_cast<std::size_t>(channels));
}

// Real-time pacing for sources that are not devices: frame k is due when its last sample would
// have been captured, (k + 1) frame durations after the first Next().
class Pacer {
 public:
  explicit Pacer(int frame_ms) : frame_ns_(frame_ms * kNsPerMs) {}
  void Wait(std::int64_t index) {
    if (index == 0) wall0_ = Clock::now();
    const auto due = wall0_ + std::chrono::nanoseconds((index + 1) * frame_ns_);
    std::this_thread::sleep_until(due);
  }

 private:
  std::int64_t frame_ns_;
  Clock::time_point wall0_;
};

// "tone:<Hz>" and "tone:chirp".
class ToneSource final : public AudioSource {
 public:
  ToneSource(double hz, bool chirp, const AudioSourceOptions& o)
      : hz_(hz), chirp_(chirp), o_(o), pacer_(o.frame_ms) {
    spf_ = static_cast<int>(o.sample_rate / 1000 * static_cast<std::uint32_t>(o.frame_ms));
  }
  Expected<bool> Next(AudioFrame& out) override {
    if (o_.realtime) pacer_.Wait(index_);
    StartFrame(out, index_, o_.t_start_ns + index_ * o_.frame_ms * kNsPerMs, o_.sample_rate,
               o_.channels, spf_);
    const double dt = 1.0 / static_cast<double>(o_.sample_rate);
    constexpr double kTwoPi = 2.0 * std::numbers::pi;
    const std::size_t ch = static_cast<std::size_t>(o_.channels);
    for (std::size_t i = 0; i < static_cast<std::size_t>(spf_); ++i) {
      double v;
      if (chirp_) {
        // A glide from 150 to 2000 Hz over each 2 s period with its second harmonic at half
        // amplitude, under a raised-cosine envelope at 4 Hz (about the syllable rate of speech).
        const double t = static_cast<double>(sample_ % (2 * o_.sample_rate)) * dt;
        const double f = 150.0 + 1850.0 * t / 2.0;
        phase_ += kTwoPi * f * dt;
        const double env = 0.5 - 0.5 * std::cos(kTwoPi * 4.0 * t);
        v = 0.3 * env * (std::sin(phase_) + 0.5 * std::sin(2.0 * phase_));
      } else {
        // The phase from the sample count, so it does not drift over hours of samples.
        const double cycles = std::fmod(static_cast<double>(sample_) * hz_ * dt, 1.0);
        v = 0.25 * std::sin(kTwoPi * cycles);
      }
      if (phase_ > kTwoPi) phase_ -= kTwoPi;
      ++sample_;
      const auto s = static_cast<std::int16_t>(std::lround(v * 32767.0));
      std::fill_n(out.samples.begin() + static_cast<std::ptrdiff_t>(i * ch), ch, s);
    }
    ++index_;
    return true;
  }
  std::uint32_t sample_rate() const override { return o_.sample_rate; }
  int channels() const override { return o_.channels; }
  int samples_per_frame() const override { return spf_; }
  std::string Describe() const override {
    return fmt::format("tone {}, {} Hz {}", chirp_ ? "chirp" : fmt::format("{} Hz", hz_),
                       o_.sample_rate, ChannelText(o_.channels));
  }

 private:
  double hz_;
  bool chirp_;
  AudioSourceOptions o_;
  Pacer pacer_;
  int spf_ = 0;
  std::int64_t index_ = 0;
  std::uint64_t sample_ = 0;
  double phase_ = 0.0;
};

// I0, the modified Bessel function of the first kind of order 0 (its power series), for the
// Kaiser window.
double BesselI0(double x) {
  double sum = 1.0, term = 1.0;
  for (int k = 1; k < 100 && term > 1e-12 * sum; ++k) {
    const double f = x / (2.0 * k);
    term *= f * f;
    sum += term;
  }
  return sum;
}

// Sample-rate conversion by bandlimited interpolation (J. O. Smith and P. Gossett, "A flexible
// sampling-rate conversion method", ICASSP 1984): output sample n lies at input position
// n * in_rate / out_rate and is the input convolved with a Kaiser-windowed sinc (beta 8, 16 zero
// crossings each side) centred there, cut off at 0.92 of the lower Nyquist frequency. The filter
// is tabulated per output phase (exact for up to 4096 phases, the nearest of 4096 beyond), each
// phase normalized to unit DC gain. Done once, when a file opens.
std::vector<std::int16_t> Resample(std::span<const std::int16_t> in, int channels,
                                   std::uint32_t in_rate, std::uint32_t out_rate) {
  constexpr double kBeta = 8.0;
  constexpr double kZeroCrossings = 16.0;
  const std::uint64_t g = std::gcd(std::uint64_t{in_rate}, std::uint64_t{out_rate});
  const std::uint64_t up = out_rate / g, down = in_rate / g;
  const double fc = 0.92 * std::min(1.0, static_cast<double>(out_rate) / in_rate);
  const int half = static_cast<int>(std::ceil(kZeroCrossings / fc));
  const int taps = 2 * half;
  const std::uint64_t phases = std::min<std::uint64_t>(up, 4096);
  std::vector<float> table(static_cast<std::size_t>(phases) * static_cast<std::size_t>(taps));
  const double i0_beta = BesselI0(kBeta);
  std::vector<double> h(static_cast<std::size_t>(taps));
  for (std::uint64_t p = 0; p < phases; ++p) {
    const double frac = static_cast<double>(p) / static_cast<double>(phases);
    float* row = table.data() + p * static_cast<std::uint64_t>(taps);
    double sum = 0.0;
    std::fill(h.begin(), h.end(), 0.0);
    for (int i = 0; i < taps; ++i) {
      const double u = frac - static_cast<double>(i - half + 1);  // from input tap to output
      const double r = u / half;
      if (std::abs(r) >= 1.0) continue;
      const double x = std::numbers::pi * fc * u;
      const double sinc = std::abs(x) < 1e-12 ? 1.0 : std::sin(x) / x;
      h[static_cast<std::size_t>(i)] =
          fc * sinc * BesselI0(kBeta * std::sqrt(1.0 - r * r)) / i0_beta;
      sum += h[static_cast<std::size_t>(i)];
    }
    for (int i = 0; i < taps; ++i)
      row[i] = static_cast<float>(h[static_cast<std::size_t>(i)] / sum);
  }
  const std::size_t ch = static_cast<std::size_t>(channels);
  const auto frames_in = static_cast<std::int64_t>(in.size() / ch);
  const auto frames_out =
      static_cast<std::int64_t>((static_cast<std::uint64_t>(frames_in) * up + down - 1) / down);
  std::vector<std::int16_t> out(static_cast<std::size_t>(frames_out) * ch);
  for (std::int64_t n = 0; n < frames_out; ++n) {
    const std::uint64_t pos = static_cast<std::uint64_t>(n) * down;
    const auto k0 = static_cast<std::int64_t>(pos / up);
    const std::uint64_t p = (pos % up) * phases / up;
    const float* row = table.data() + p * static_cast<std::uint64_t>(taps);
    const std::int64_t first = k0 - half + 1;
    const int i_lo = static_cast<int>(std::max<std::int64_t>(0, -first));
    const int i_hi = static_cast<int>(std::min<std::int64_t>(taps, frames_in - first));
    for (std::size_t c = 0; c < ch; ++c) {
      double acc = 0.0;
      for (int i = i_lo; i < i_hi; ++i)
        acc += row[i] * static_cast<double>(in[static_cast<std::size_t>(first + i) * ch + c]);
      const double v = std::clamp(std::round(acc), -32768.0, 32767.0);
      out[static_cast<std::size_t>(n) * ch + c] = static_cast<std::int16_t>(v);
    }
  }
  return out;
}

// A WAV file, read whole at open.
class WavSource final : public AudioSource {
 public:
  WavSource(std::string path, WavAudio audio, std::uint32_t file_rate, const AudioSourceOptions& o)
      : path_(std::move(path)),
        audio_(std::move(audio)),
        file_rate_(file_rate),
        o_(o),
        pacer_(o.frame_ms) {
    spf_ = static_cast<int>(audio_.sample_rate / 1000 * static_cast<std::uint32_t>(o.frame_ms));
  }
  Expected<bool> Next(AudioFrame& out) override {
    const std::size_t total = audio_.samples.size();
    if (pos_ >= total) {
      if (!o_.loop || total == 0) return false;
      pos_ = 0;
    }
    if (o_.realtime) pacer_.Wait(index_);
    StartFrame(out, index_, o_.t_start_ns + index_ * o_.frame_ms * kNsPerMs, audio_.sample_rate,
               audio_.channels, spf_);
    const std::size_t n = std::min(out.samples.size(), total - pos_);
    std::copy_n(audio_.samples.begin() + static_cast<std::ptrdiff_t>(pos_), n, out.samples.begin());
    std::fill(out.samples.begin() + static_cast<std::ptrdiff_t>(n), out.samples.end(),
              std::int16_t{0});
    pos_ += n;
    ++index_;
    return true;
  }
  std::uint32_t sample_rate() const override { return audio_.sample_rate; }
  int channels() const override { return audio_.channels; }
  int samples_per_frame() const override { return spf_; }
  std::string Describe() const override {
    const std::string rate =
        file_rate_ == audio_.sample_rate
            ? fmt::format("{} Hz", file_rate_)
            : fmt::format("{} Hz resampled to {} Hz", file_rate_, audio_.sample_rate);
    return fmt::format("{} ({} {}, {:.2f} s)", path_, rate, ChannelText(audio_.channels),
                       static_cast<double>(audio_.frames()) / audio_.sample_rate);
  }

 private:
  std::string path_;
  WavAudio audio_;
  std::uint32_t file_rate_;
  AudioSourceOptions o_;
  Pacer pacer_;
  int spf_ = 0;
  std::size_t pos_ = 0;
  std::int64_t index_ = 0;
};

#ifdef TELEMESH_HAVE_ALSA
std::int64_t MonotonicNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

// An ALSA capture device, blocking reads of one frame each. Stamps: the first frame after open or
// an overrun anchors the sample count to the monotonic clock (now minus the samples read and still
// buffered); later frames follow from the sample count, so they are exactly one frame apart, and
// are re-anchored when the device clock drifts more than 2 ms from the monotonic clock.
class AlsaSource final : public AudioSource {
 public:
  AlsaSource(std::string device, snd_pcm_t* pcm, const AudioSourceOptions& o)
      : device_(std::move(device)), pcm_(pcm), o_(o) {
    spf_ = static_cast<int>(o.sample_rate / 1000 * static_cast<std::uint32_t>(o.frame_ms));
  }
  ~AlsaSource() override { snd_pcm_close(pcm_); }
  AlsaSource(const AlsaSource&) = delete;
  AlsaSource& operator=(const AlsaSource&) = delete;

  Expected<bool> Next(AudioFrame& out) override {
    StartFrame(out, index_, 0, o_.sample_rate, o_.channels, spf_);
    snd_pcm_uframes_t got = 0;
    const auto want = static_cast<snd_pcm_uframes_t>(spf_);
    while (got < want) {
      const snd_pcm_sframes_t r = snd_pcm_readi(
          pcm_, out.samples.data() + got * static_cast<snd_pcm_uframes_t>(o_.channels), want - got);
      if (r >= 0) {
        got += static_cast<snd_pcm_uframes_t>(r);
        continue;
      }
      // Overrun or suspend: samples were lost; restart and drop the partial frame.
      const int rec = snd_pcm_recover(pcm_, static_cast<int>(r), 1);
      if (rec < 0) {
        return MakeError(ErrorCode::kIo, fmt::format("alsa:{}: capture failed: {}", device_,
                                                     snd_strerror(static_cast<int>(r))));
      }
      anchored_ = false;
      got = 0;
    }
    snd_pcm_sframes_t delay = 0;
    if (snd_pcm_delay(pcm_, &delay) < 0 || delay < 0) delay = 0;
    const double ns_per_sample = 1e9 / static_cast<double>(o_.sample_rate);
    const std::int64_t measured =
        MonotonicNs() -
        static_cast<std::int64_t>(static_cast<double>(delay + spf_) * ns_per_sample);
    std::int64_t t =
        anchor_ns_ +
        static_cast<std::int64_t>(static_cast<double>(samples_ - anchor_samples_) * ns_per_sample);
    if (!anchored_ || std::llabs(measured - t) > 2 * kNsPerMs) {
      t = std::max(measured, last_t_ + 1);
      anchor_ns_ = t;
      anchor_samples_ = samples_;
      anchored_ = true;
    }
    out.t_capture_ns = t;
    last_t_ = t;
    samples_ += spf_;
    ++index_;
    return true;
  }
  std::uint32_t sample_rate() const override { return o_.sample_rate; }
  int channels() const override { return o_.channels; }
  int samples_per_frame() const override { return spf_; }
  std::string Describe() const override {
    return fmt::format("alsa:{} ({} Hz {})", device_, o_.sample_rate, ChannelText(o_.channels));
  }

 private:
  std::string device_;
  snd_pcm_t* pcm_;
  AudioSourceOptions o_;
  int spf_ = 0;
  std::int64_t index_ = 0;
  std::int64_t samples_ = 0;
  bool anchored_ = false;
  std::int64_t anchor_ns_ = 0, anchor_samples_ = 0;
  std::int64_t last_t_ = std::numeric_limits<std::int64_t>::min() / 2;
};

// ALSA reports its errors on stderr by default; telemesh returns them as values instead.
void SilentAlsaErrors(const char*, int, const char*, int, const char*, ...) {}

Expected<std::unique_ptr<AudioSource>> OpenAlsa(std::string_view device,
                                                const AudioSourceOptions& o) {
  snd_lib_error_set_handler(&SilentAlsaErrors);
  const std::string dev(device.empty() ? "default" : device);
  snd_pcm_t* pcm = nullptr;
  int err = snd_pcm_open(&pcm, dev.c_str(), SND_PCM_STREAM_CAPTURE, 0);
  if (err < 0) {
    return MakeError(
        ErrorCode::kNotFound,
        fmt::format("alsa:{}: cannot open the capture device: {}", dev, snd_strerror(err)));
  }
  // Interleaved S16_LE at the asked rate (ALSA's plug layer converts if the hardware cannot), with
  // a buffer of four frames.
  err = snd_pcm_set_params(pcm, SND_PCM_FORMAT_S16_LE, SND_PCM_ACCESS_RW_INTERLEAVED,
                           static_cast<unsigned>(o.channels), o.sample_rate, 1,
                           static_cast<unsigned>(4 * o.frame_ms * 1000));
  if (err < 0) {
    snd_pcm_close(pcm);
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("alsa:{}: cannot capture {} Hz {} 16-bit: {}", dev, o.sample_rate,
                                 ChannelText(o.channels), snd_strerror(err)));
  }
  return std::unique_ptr<AudioSource>(std::make_unique<AlsaSource>(dev, pcm, o));
}
#endif

}  // namespace

bool IsOpusSampleRate(std::uint32_t r) {
  return r == 8000 || r == 12000 || r == 16000 || r == 24000 || r == 48000;
}

Expected<std::unique_ptr<AudioSource>> OpenAudioSource(std::string_view name,
                                                       const AudioSourceOptions& options) {
  TELEMESH_RETURN_IF_ERROR(CheckOptions(options));
  if (name.starts_with("alsa:")) {
    TELEMESH_RETURN_IF_ERROR(CheckRate(options.sample_rate, name));
#ifdef TELEMESH_HAVE_ALSA
    return OpenAlsa(name.substr(5), options);
#else
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("{}: this build has no ALSA (it needs libasound2-dev)", name));
#endif
  }
  if (name.starts_with("tone:")) {
    TELEMESH_RETURN_IF_ERROR(CheckRate(options.sample_rate, name));
    const std::string_view arg = name.substr(5);
    if (arg == "chirp")
      return std::unique_ptr<AudioSource>(std::make_unique<ToneSource>(0.0, true, options));
    double hz = 0;
    const auto [end, ec] = std::from_chars(arg.data(), arg.data() + arg.size(), hz);
    const double nyquist = options.sample_rate / 2.0;
    if (ec != std::errc() || end != arg.data() + arg.size() || !(hz >= 1.0) || !(hz < nyquist)) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("{}: '{}' is not 'chirp' or a frequency from 1 Hz to below {} Hz", name, arg,
                      nyquist));
    }
    return std::unique_ptr<AudioSource>(std::make_unique<ToneSource>(hz, false, options));
  }
  const std::string path(name);
  TELEMESH_ASSIGN_OR_RETURN(WavAudio audio, ReadWav(path));
  const std::uint32_t file_rate = audio.sample_rate;
  if (!IsOpusSampleRate(file_rate)) {
    if (!options.resample) TELEMESH_RETURN_IF_ERROR(CheckRate(file_rate, path));
    TELEMESH_RETURN_IF_ERROR(CheckRate(options.sample_rate, "audio option sample_rate"));
    // The converted copy is held whole, like the file: at most 2^31 samples (4 GiB).
    const double out_samples = static_cast<double>(audio.samples.size()) * options.sample_rate /
                               static_cast<double>(file_rate);
    if (out_samples > static_cast<double>(std::int64_t{1} << 31)) {
      return MakeError(ErrorCode::kOutOfRange,
                       fmt::format("{}: {:.0f} samples after resampling to {} Hz exceed 2^31", path,
                                   out_samples, options.sample_rate));
    }
    audio.samples = Resample(audio.samples, audio.channels, file_rate, options.sample_rate);
    audio.sample_rate = options.sample_rate;
  }
  return std::unique_ptr<AudioSource>(
      std::make_unique<WavSource>(path, std::move(audio), file_rate, options));
}

}  // namespace telemesh::io
