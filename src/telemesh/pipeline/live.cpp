#include "telemesh/pipeline/live.hpp"

#include <map>
#include <optional>
#include <thread>

#include <fmt/format.h>

#include "telemesh/codec/audio.hpp"
#include "telemesh/core/process_cpu.hpp"
#include "telemesh/pipeline/internal/source_reader.hpp"
#include "telemesh/transport/clock.hpp"

namespace telemesh::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

bool Stopped(const std::atomic<bool>* stop) {
  return stop && stop->load(std::memory_order_relaxed);
}

// The audio track: reads the source (paced by itself) and sends one Opus packet per frame until
// `done`. Errors end the track, not the stream; they are returned at the end.
Status SendAudio(io::AudioSource& source, transport::Client& client, int bitrate_bps,
                 const std::atomic<bool>& done, std::size_t& packets) {
  codec::AudioEncoderConfig config;
  config.sample_rate = source.sample_rate();
  config.channels = source.channels();
  config.frame_ms = source.samples_per_frame() * 1000 / static_cast<int>(source.sample_rate());
  config.bitrate_bps = bitrate_bps;
  auto encoder = codec::AudioEncoder::Create(config);
  if (!encoder) return Unexpected(encoder.error().WithContext("audio"));
  codec::StreamInfo info;
  info.stream_id = kAudioStreamId;
  info.kind = "audio";
  info.sample_rate = config.sample_rate;
  info.channels = static_cast<std::uint32_t>(config.channels);
  info.frame_ms = static_cast<std::uint32_t>(config.frame_ms);
  codec::MessageHeader h;
  h.type = codec::MessageType::kStreamInfo;
  h.stream_id = kAudioStreamId;
  h.sender_id = client.client_id();
  client.Send(MakeMessage(h, codec::ToPayload(info)));
  io::AudioFrame frame;
  std::vector<std::uint8_t> payload(codec::kMaxAudioPayloadBytes);
  h.type = codec::MessageType::kAudio;
  h.flags = codec::kFlagKeyframe;
  while (!done.load(std::memory_order_relaxed)) {
    auto more = source.Next(frame);
    if (!more) return Unexpected(more.error().WithContext("audio"));
    if (!*more) break;
    auto n = encoder->Encode(frame.samples, payload);
    if (!n) return Unexpected(n.error().WithContext("audio"));
    h.capture_time_ns = frame.t_capture_ns;
    client.Send(MakeMessage(h, std::span(payload).first(*n)));
    ++h.sequence;
    ++packets;
  }
  return {};
}

}  // namespace

Expected<LiveSendStats> RunLiveSender(FrameSource& source, StreamSender& sender,
                                      transport::Client& client, const Parallel& pool,
                                      const LiveSendOptions& options,
                                      const std::function<void(const SenderFrame&)>& on_frame) {
  LiveSendStats stats;
  stats.tier_frames.assign(sender.tiers().size(), 0);
  sender.SetSenderId(client.client_id());
  for (const SharedMessage& m : sender.StreamInfoMessages()) {
    if (!client.Send(m))
      return Unexpected(ErrorCode::kIo, "stream: the relay connection is closed");
  }
  std::atomic<bool> audio_done{false};
  Status audio_status;
  std::thread audio;
  if (options.audio) {
    audio = std::thread([&] {
      audio_status = SendAudio(*options.audio, client, options.audio_bitrate_bps, audio_done,
                               stats.audio_packets);
    });
  }
  struct JoinAudio {
    std::atomic<bool>& done;
    std::thread& thread;
    ~JoinAudio() {
      done = true;
      if (thread.joinable()) thread.join();
    }
  } join_audio{audio_done, audio};
  TierFeedback feedback;
  FrameSet set;
  SenderFrame frame;
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::max(options.fps, 1.0)));
  // Read ahead, the reader pacing the source at the capture rate (live); in turn, this loop paces.
  std::optional<internal::SourceReader> reader;
  if (options.prefetch) {
    reader.emplace(source, options.realtime ? period : Clock::duration::zero());
  }
  const auto start = Clock::now();
  while (!Stopped(options.stop) && (options.frames <= 0 || stats.frames < options.frames)) {
    // Relay stats (viewers, the best tier any viewer takes) and errors, without waiting.
    for (;;) {
      auto m = client.Receive(std::chrono::milliseconds(0));
      if (!m) return Unexpected(m.error().WithContext("stream: relay"));
      if (!*m) break;
      if ((*m)->header.type == codec::MessageType::kStats) {
        if (auto s = codec::ParseStats((*m)->payload())) {
          stats.viewers = s->viewers;
          feedback.wanted_tier =
              s->viewers > 0 ? std::optional<std::uint32_t>(s->wanted_tier) : std::nullopt;
        }
      }
      // Everything else from the relay (control, bye) needs no answer: every frame is a keyframe
      // and the relay repeats the stream infos to viewers that join later.
    }
    const auto source_t0 = Clock::now();
    double source_ms = 0, ready_ago_ms = 0;
    auto more = reader ? reader->Next(set, source_ms, &ready_ago_ms) : source.Next(set);
    if (!more) return Unexpected(more.error());
    if (!*more) break;
    if (!reader) {
      source_ms = std::chrono::duration<double, std::milli>(Clock::now() - source_t0).count();
    }
    stats.source_ms.push_back(source_ms);
    // What the source's time takes from the frame period (a live simulator renders here): all of it
    // when read in turn; read ahead, only what it takes beyond a period (the pipeline then has the
    // whole period, and the cores it shares with the source show in its own frame times).
    const double period_ms = std::chrono::duration<double, std::milli>(period).count();
    const double taken_ms = reader ? std::max(0.0, source_ms - period_ms) : source_ms;
    // (The first frame set pays for the source's start-up and does not count.)
    if (stats.frames == 1) feedback.source_ms = taken_ms;
    if (stats.frames > 1) feedback.source_ms = 0.9 * feedback.source_ms + 0.1 * taken_ms;
    // Captured when the source had it ready (a set read ahead may have waited for the one before).
    const std::int64_t t_capture =
        transport::NowNs() - static_cast<std::int64_t>(ready_ago_ms * 1e6);
    const double cpu0 = ProcessCpuMs();
    feedback.queued_bytes = client.queued_bytes();
    feedback.uplink_kbps = client.send_kbps();
    if (auto st = sender.Process(set, pool, t_capture, feedback, frame); !st) {
      return Unexpected(st.error());
    }
    stats.cpu_ms.push_back(ProcessCpuMs() - cpu0);
    stats.frame_ms.push_back(frame.total_ms);
    for (const SharedMessage& m : frame.messages) {
      if (client.Send(m)) {
        stats.bytes += m->size();
      } else {
        ++stats.dropped;
      }
    }
    for (const SenderTierStats& t : frame.tiers) ++stats.tier_frames[t.tier];
    ++stats.frames;
    if (on_frame) on_frame(frame);
    if (options.realtime && !reader) std::this_thread::sleep_until(start + period * stats.frames);
  }
  stats.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  audio_done = true;
  if (audio.joinable()) audio.join();
  if (!audio_status) return Unexpected(audio_status.error());
  return stats;
}

Expected<LiveReceiveStats> RunLiveReceiver(
    transport::Client& client, const LiveReceiveOptions& options,
    const std::function<void(const ReceivedFrame&)>& on_frame) {
  LiveReceiveStats stats;
  StreamReceiver receiver;
  ReceivedFrame frame;
  std::optional<codec::AudioDecoder> audio;
  std::vector<std::int16_t> pcm;
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint64_t> next_sequence;
  const auto start = Clock::now();
  auto last_message = start;
  while (!Stopped(options.stop) && (options.frames <= 0 || stats.frames < options.frames)) {
    auto m = client.Receive(std::chrono::milliseconds(100));
    if (!m) return Unexpected(m.error().WithContext("receive: relay"));
    if (!*m) {
      if (Clock::now() - last_message > options.idle_timeout) break;
      continue;
    }
    last_message = Clock::now();
    stats.bytes += (*m)->bytes.size();
    const codec::MessageView view{(*m)->header, (*m)->payload()};
    if (view.header.type == codec::MessageType::kStreamInfo) {
      auto info = codec::ParseStreamInfo(view.payload);
      if (info && info->kind == "audio") {
        auto dec = codec::AudioDecoder::Create(
            {.sample_rate = info->sample_rate, .channels = static_cast<int>(info->channels)});
        if (!dec) return Unexpected(dec.error().WithContext("receive: audio"));
        audio.emplace(std::move(*dec));
        pcm.resize(audio->max_output_samples());
        continue;
      }
    }
    if (view.header.type == codec::MessageType::kAudio) {
      if (!audio) continue;  // before its stream info
      auto r = audio->Decode(view.header.sequence, view.payload, pcm);
      if (!r) return Unexpected(r.error().WithContext("receive: audio"));
      if (r->stale) continue;
      stats.audio_times_ns.push_back(view.header.capture_time_ns);
      stats.audio_samples += static_cast<std::size_t>(r->samples_per_channel);
      continue;
    }
    auto decoded = receiver.OnMessage(view, frame);
    if (!decoded) return Unexpected(decoded.error());
    if (!*decoded) continue;
    const std::int64_t now_relay = transport::NowNs() + client.clock_offset_ns();
    stats.latency_ms.push_back(static_cast<double>(now_relay - frame.capture_time_ns) * 1e-6);
    stats.decode_ms.push_back(frame.decode_ms);
    stats.frame_times_ns.push_back(frame.capture_time_ns);
    auto [it, fresh] =
        next_sequence.try_emplace({frame.sender_id, frame.stream_id}, frame.sequence);
    if (!fresh && frame.sequence > it->second) stats.gaps += frame.sequence - it->second;
    it->second = frame.sequence + 1;
    ++stats.frames;
    if (on_frame) on_frame(frame);
  }
  stats.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  return stats;
}

}  // namespace telemesh::pipeline
