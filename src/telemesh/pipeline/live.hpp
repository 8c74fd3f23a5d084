// The live stream's loops over a relay connection (docs/streaming.md): the sender reads frame sets,
// encodes them (StreamSender) and sends them at the capture rate; the viewer receives and decodes
// them (StreamReceiver). `telemesh stream`, `receive`, `demo` and `bench stream` run these.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <vector>

#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/io/audio_source.hpp"
#include "telemesh/pipeline/stream.hpp"
#include "telemesh/transport/client.hpp"

namespace telemesh::pipeline {

struct LiveSendOptions {
  int frames = 0;        // stop after this many frame sets (0: until the source ends or stop)
  double fps = 30;       // the capture rate a live source is paced at
  bool realtime = true;  // pace at fps (a live source); false: as fast as possible
  // Read the next frame set on a thread of its own while this one is processed (a source that
  // renders or decodes its frames then overlaps with the pipeline instead of adding to its time).
  bool prefetch = true;
  const std::atomic<bool>* stop = nullptr;  // set from elsewhere to end the loop
  // Audio to send beside the meshes (may be null): Opus packets of its frames on their own thread,
  // stamped on the meshes' capture clock (transport::NowNs; the source's t_start_ns must be on it).
  io::AudioSource* audio = nullptr;
  int audio_bitrate_bps = 32000;
};

struct LiveSendStats {
  int frames = 0;
  std::size_t bytes = 0;                 // wire bytes queued
  std::size_t dropped = 0;               // messages the client's queue refused
  std::vector<double> frame_ms;          // per frame set: StreamSender::Process
  std::vector<double> cpu_ms;            // per frame set: this process's CPU time (all threads)
  std::vector<double> source_ms;         // per frame set: the source's Next (a simulator's render)
                                         // (read ahead: its own time, overlapped with the pipeline)
  std::vector<std::size_t> tier_frames;  // per tier: frames encoded
  double wall_s = 0;
  std::uint32_t viewers = 0;  // from the relay's last stats
  std::size_t audio_packets = 0;
};

// Sends `sender`'s stream infos, then one frame set after another. `on_frame` (may be empty) is
// called after each with the frame's output. Stops at the end of the source, after
// options.frames, when *options.stop is set, or on a connection error (returned).
Expected<LiveSendStats> RunLiveSender(FrameSource& source, StreamSender& sender,
                                      transport::Client& client, const Parallel& pool,
                                      const LiveSendOptions& options,
                                      const std::function<void(const SenderFrame&)>& on_frame = {});

struct LiveReceiveOptions {
  int frames = 0;  // stop after this many decoded frames (0: until stop or the connection ends)
  std::chrono::milliseconds idle_timeout{10000};  // no message for this long ends the loop
  const std::atomic<bool>* stop = nullptr;
};

struct LiveReceiveStats {
  int frames = 0;
  std::size_t bytes = 0;
  std::size_t gaps = 0;            // frames lost (sequence gaps per stream)
  std::vector<double> latency_ms;  // capture (relay clock) to decoded, per frame
  std::vector<double> decode_ms;
  std::vector<std::int64_t> frame_times_ns;  // capture times of the decoded mesh frames
  std::vector<std::int64_t> audio_times_ns;  // capture times of the audio packets
  std::size_t audio_samples = 0;             // decoded, per channel
  double wall_s = 0;
};

// Receives and decodes until done; `on_frame` (may be empty) sees each decoded frame.
Expected<LiveReceiveStats> RunLiveReceiver(
    transport::Client& client, const LiveReceiveOptions& options,
    const std::function<void(const ReceivedFrame&)>& on_frame = {});

}  // namespace telemesh::pipeline
