// Audio sources: fixed-duration frames of interleaved 16-bit PCM, each stamped with the capture
// time of its first sample (docs/audio.md). Opened by name: a WAV file path, "tone:<Hz>" or
// "tone:chirp" (generated test signals), or "alsa:<device>" (an ALSA capture device, in builds
// with ALSA).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::io {

struct AudioSourceOptions {
  int frame_ms = 20;  // frame duration: 10, 20, 40 or 60 ms (the Opus packet durations)
  // Pace Next() to the capture clock, as a device would: a frame is returned once its last sample
  // would have been captured (files and tones; a device is paced by itself).
  bool realtime = false;
  // Files and tones: the capture time of the first sample. Devices stamp with CLOCK_MONOTONIC
  // (std::chrono::steady_clock), the clock of live depth cameras.
  std::int64_t t_start_ns = 0;
  bool loop = false;  // files: start again at the end (timestamps keep counting) instead of ending
  // Generated tones and devices: samples per second (8000, 12000, 16000, 24000 or 48000) and
  // channels (1 .. 8; a tone writes the same signal into each).
  std::uint32_t sample_rate = 48000;
  int channels = 1;
  // WAV files at a rate Opus cannot take: resample to `sample_rate` (bandlimited interpolation,
  // once at open), or refuse them (false).
  bool resample = true;
};

// One frame. The buffer keeps its allocation from call to call.
struct AudioFrame {
  std::int64_t index = 0;         // frames delivered before this one
  std::int64_t t_capture_ns = 0;  // capture time of the first sample
  std::uint32_t sample_rate = 0;
  int channels = 0;
  int samples_per_channel = 0;        // frame_ms * sample_rate / 1000
  std::vector<std::int16_t> samples;  // samples_per_channel * channels, channel-interleaved
};

// The one interface between audio sources and the encoder. Thread-safety: one caller at a time.
class AudioSource {
 public:
  virtual ~AudioSource() = default;
  // Fills `out` with the next frame; false at the end (files without loop), or the error.
  // Stamps increase strictly. Consecutive frames of a file or tone are exactly one frame duration
  // apart; a device's follow its sample count and are re-anchored to the clock after an overrun
  // (lost samples) or a drift of more than 2 ms (docs/audio.md).
  virtual Expected<bool> Next(AudioFrame& out) = 0;
  virtual std::uint32_t sample_rate() const = 0;
  virtual int channels() const = 0;
  virtual int samples_per_frame() const = 0;  // per channel
  virtual std::string Describe() const = 0;   // "tone 440 Hz, 48000 Hz mono", ...
};

// The sample rates a source may have (Opus's): 8000, 12000, 16000, 24000, 48000.
bool IsOpusSampleRate(std::uint32_t sample_rate);

// Opens `name`: "tone:<Hz>" (a sine of amplitude 0.25 full scale, 1 Hz up to below half the
// sample rate), "tone:chirp" (a speech-like test signal: a 150-2000 Hz glide with a syllable-rate
// envelope, repeating every 2 s), "alsa:<device>" (e.g. "alsa:default"), or a WAV file path (its
// own rate and channels, or resampled as the options say; the last frame is padded with silence).
// A WAV is read whole at open. A tone or device rate Opus cannot take is kUnsupported naming it.
// Without ALSA in the build, "alsa:..." is kUnsupported saying so.
Expected<std::unique_ptr<AudioSource>> OpenAudioSource(std::string_view name,
                                                       const AudioSourceOptions& options = {});

}  // namespace telemesh::io
