#include "stream_options.hpp"

#include <charconv>

#include <fmt/format.h>

#include "telemesh/transport/clock.hpp"

namespace telemesh::app {

void AddStreamOptions(CLI::App* sub, StreamOptions& options) {
  sub->add_option("--tiers", options.tiers,
                  "Quality tiers to offer, best first, from high (5 mm, full-resolution texture), "
                  "medium (1 cm, half resolution), low (1 cm decimated, quarter resolution), "
                  "minimal (2 cm, vertex colours)")
      ->default_val(options.tiers);
  sub->add_option(
         "--geometry", options.geometry,
         "Geometry codec: meshopt, raw+lzf, raw+zlib or draco (draco: viewers must opt in, "
         "its decoder is not hardened)")
      ->default_val(options.geometry);
  sub->add_option("--max-bitrate", options.max_bitrate,
                  "Cap on the stream's bitrate, e.g. 6M or 800k (0 = none); the sender moves "
                  "between tiers to hold it")
      ->default_val(options.max_bitrate);
  sub->add_flag("--send-uvs", options.send_uvs,
                "Send texture coordinates instead of letting viewers recompute them from the rig");
  sub->add_option("--audio", options.audio,
                  "Audio to send with the meshes: a WAV file, tone:HZ, tone:chirp or alsa:DEVICE "
                  "(default: none)");
  sub->add_option("--audio-kbps", options.audio_kbps, "Opus bitrate of the audio, kbit/s")
      ->default_val(options.audio_kbps)
      ->check(CLI::Range(6, 510));
}

Expected<std::unique_ptr<io::AudioSource>> OpenStreamAudio(const StreamOptions& options) {
  if (options.audio.empty()) return std::unique_ptr<io::AudioSource>();
  io::AudioSourceOptions o;
  o.realtime = true;
  o.loop = true;
  o.t_start_ns = transport::NowNs();
  auto source = io::OpenAudioSource(options.audio, o);
  if (!source) return Unexpected(source.error().WithContext("--audio"));
  return std::move(*source);
}

Expected<double> ParseBitrateKbps(const std::string& text) {
  double scale = 1;  // kbit/s
  std::string number = text;
  if (!number.empty() && (number.back() == 'M' || number.back() == 'm')) {
    scale = 1000;
    number.pop_back();
  } else if (!number.empty() && (number.back() == 'k' || number.back() == 'K')) {
    number.pop_back();
  }
  double v = 0;
  const auto [p, ec] = std::from_chars(number.data(), number.data() + number.size(), v);
  if (number.empty() || ec != std::errc() || p != number.data() + number.size() || v < 0) {
    return Unexpected(ErrorCode::kInvalidArgument,
                      fmt::format("--max-bitrate: '{}' is not a bitrate like 6M, 800k or 0", text));
  }
  return v * scale;
}

Expected<pipeline::SenderConfig> ToSenderConfig(const StreamOptions& options,
                                                const CaptureOptions& capture) {
  pipeline::SenderConfig config;
  auto c = ToCaptureConfig(capture);
  if (!c) return Unexpected(c.error());
  config.capture = *c;
  auto tiers = pipeline::ParseTiers(options.tiers);
  if (!tiers) return Unexpected(tiers.error().WithContext("--tiers"));
  config.tiers = *tiers;
  auto backend = codec::ParseGeometryBackend(options.geometry);
  if (!backend) return Unexpected(backend.error().WithContext("--geometry"));
  if (!codec::GeometryBackendAvailable(*backend)) {
    return Unexpected(ErrorCode::kUnsupported,
                      fmt::format("--geometry: {} is not in this build", options.geometry));
  }
  config.backend = *backend;
  auto kbps = ParseBitrateKbps(options.max_bitrate);
  if (!kbps) return Unexpected(kbps.error());
  config.control.max_kbps = *kbps;
  config.send_uvs = options.send_uvs;
  return config;
}

std::string RedactUrl(const std::string& url) {
  const std::size_t at = url.find("token=");
  if (at == std::string::npos) return url;
  const std::size_t end = url.find('&', at);
  return url.substr(0, at + 6) + "***" + (end == std::string::npos ? "" : url.substr(end));
}

}  // namespace telemesh::app
