// The live stream's command-line options, shared by `stream` and `demo`: one place maps flags to
// pipeline::SenderConfig.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

#include "capture_options.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/io/audio_source.hpp"
#include "telemesh/pipeline/live.hpp"
#include "telemesh/pipeline/stream.hpp"

namespace telemesh::app {

struct StreamOptions {
  std::string tiers = "high,medium,low,minimal";
  std::string geometry = "meshopt";
  std::string max_bitrate = "0";  // "6M", "800k", "0" = no cap
  bool send_uvs = false;
  std::string audio;  // an audio source (io/audio_source.hpp), empty = none
  int audio_kbps = 32;
  std::string room_pose = "0,0,0,0";  // X,Y,Z metres and yaw degrees about +z: the rig in the room
};

// Adds --tiers, --geometry, --max-bitrate, --send-uvs, --audio, --audio-kbps, --room-pose.
void AddStreamOptions(CLI::App* sub, StreamOptions& options);
// "6M" = 6000 kbit/s, "800k", "2500" (kbit/s); kInvalidArgument naming the flag and value.
Expected<double> ParseBitrateKbps(const std::string& text);
// kInvalidArgument naming the flag for a bad value.
Expected<pipeline::SenderConfig> ToSenderConfig(const StreamOptions& options,
                                                const CaptureOptions& capture);

// "X,Y,Z,YAW" (metres, degrees about +z) as T_room_rig; kInvalidArgument naming --room-pose.
Expected<Transform3d> ParseRoomPose(const std::string& text);

// Opens options.audio (paced in real time on the meshes' capture clock, files looped); null when
// no audio was asked for.
Expected<std::unique_ptr<io::AudioSource>> OpenStreamAudio(const StreamOptions& options);

// `stream` and `demo`: opens the audio, runs the sender loop with a progress line every 2 s and
// logs the summary, all prefixed with `command`. `last` (may be null) receives the last frame.
Expected<pipeline::LiveSendStats> RunSender(const std::string& command, FrameSource& source,
                                            pipeline::StreamSender& sender,
                                            transport::Client& client, const StreamOptions& options,
                                            int frames, bool realtime,
                                            const std::atomic<bool>* stop,
                                            pipeline::SenderFrame* last = nullptr);

// The URL with any ?token= value replaced by "***", for logs.
std::string RedactUrl(const std::string& url);

}  // namespace telemesh::app
