#include "stream_options.hpp"

#include <charconv>
#include <cmath>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "telemesh/harness/report.hpp"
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
  sub->add_option(
         "--room-pose", options.room_pose,
         "Where this rig stands in the room, X,Y,Z in metres and a yaw in degrees about +z "
         "(several capture PCs in one room each give their own)")
      ->default_val(options.room_pose);
  sub->add_option("--audio-kbps", options.audio_kbps, "Opus bitrate of the audio, kbit/s")
      ->default_val(options.audio_kbps)
      ->check(CLI::Range(6, 510));
}

Expected<Transform3d> ParseRoomPose(const std::string& text) {
  double v[4] = {0, 0, 0, 0};
  std::size_t at = 0;
  int n = 0;
  for (; n < 4 && at <= text.size(); ++n) {
    const std::size_t comma = std::min(text.find(',', at), text.size());
    const char* b = text.data() + at;
    const char* e = text.data() + comma;
    const auto [p, ec] = std::from_chars(b, e, v[n]);
    if (b == e || ec != std::errc() || p != e || !std::isfinite(v[n])) break;
    at = comma + 1;
  }
  if (n != 4 || at != text.size() + 1) {
    return Unexpected(ErrorCode::kInvalidArgument,
                      fmt::format("--room-pose: '{}' is not X,Y,Z,YAW (four numbers)", text));
  }
  return Transform3d::FromAxisAngle(Eigen::Vector3d::UnitZ(), v[3] * M_PI / 180.0,
                                    Eigen::Vector3d(v[0], v[1], v[2]));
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
  auto pose = ParseRoomPose(options.room_pose);
  if (!pose) return Unexpected(pose.error());
  config.T_room_rig = *pose;
  return config;
}

Expected<pipeline::LiveSendStats> RunSender(const std::string& command, FrameSource& source,
                                            pipeline::StreamSender& sender,
                                            transport::Client& client, const StreamOptions& options,
                                            int frames, bool realtime,
                                            const std::atomic<bool>* stop,
                                            pipeline::SenderFrame* last) {
  pipeline::LiveSendOptions live;
  live.frames = frames;
  live.realtime = realtime && source.size() < 0;
  live.stop = stop;
  auto audio = OpenStreamAudio(options);
  if (!audio) return Unexpected(audio.error());
  live.audio = audio->get();
  live.audio_bitrate_bps = options.audio_kbps * 1000;
  if (*audio) spdlog::info("{}: audio: {}", command, (*audio)->Describe());
  auto last_log = std::chrono::steady_clock::now();
  auto stats = pipeline::RunLiveSender(
      source, sender, client, Pool(), live, [&](const pipeline::SenderFrame& f) {
        if (last) *last = f;
        if (std::chrono::steady_clock::now() - last_log < std::chrono::seconds(2)) return;
        last_log = std::chrono::steady_clock::now();
        std::string tiers;
        for (const auto& t : f.tiers) {
          tiers += fmt::format(" {} {} triangles {:.1f} KB ({:.1f} + {:.1f} ms)",
                               sender.tiers()[t.tier].name, t.triangles,
                               static_cast<double>(t.bytes) / 1000.0, t.capture_ms, t.encode_ms);
        }
        spdlog::info("{}: frame {:.1f} ms;{}; {:.0f} kbit/s to the relay, {} KB queued", command,
                     f.total_ms, tiers, client.send_kbps(), client.queued_bytes() / 1000);
      });
  client.Close();
  if (!stats) return Unexpected(stats.error());
  const auto ms = harness::Summarize(stats->frame_ms);
  const auto cpu = harness::Summarize(stats->cpu_ms);
  std::string per_tier;
  for (std::size_t t = 0; t < stats->tier_frames.size(); ++t) {
    if (stats->tier_frames[t]) {
      per_tier += fmt::format(" {} {}", sender.tiers()[t].name, stats->tier_frames[t]);
    }
  }
  spdlog::info(
      "{}: {} frame sets in {:.1f} s, {:.2f} Mbit/s to the relay; median frame {:.2f} ms (p90 "
      "{:.2f}, {:.0f} fps possible), CPU {:.2f} ms per frame set ({:.0f}% of a core at 30 fps); "
      "tiers:{}; {} audio packets; {} messages dropped by a full send queue",
      command, stats->frames, stats->wall_s,
      stats->wall_s > 0 ? static_cast<double>(stats->bytes) * 8e-6 / stats->wall_s : 0.0, ms.median,
      ms.p90, 1000.0 / std::max(ms.median, 1e-3), cpu.median, cpu.median / 33.333 * 100.0, per_tier,
      stats->audio_packets, stats->dropped);
  return stats;
}

std::string RedactUrl(const std::string& url) {
  const std::size_t at = url.find("token=");
  if (at == std::string::npos) return url;
  const std::size_t end = url.find('&', at);
  return url.substr(0, at + 6) + "***" + (end == std::string::npos ? "" : url.substr(end));
}

}  // namespace telemesh::app
