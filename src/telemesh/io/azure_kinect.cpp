#include "telemesh/io/azure_kinect.hpp"

#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/image_codec.hpp"

#ifdef TELEMESH_HAVE_FFMPEG
extern "C" {
#include <libavformat/avformat.h>
#include <libavutil/log.h>
}
#endif

namespace telemesh::io {
namespace {

struct ModeInfo {
  int binned_w, binned_h, crop_x, crop_y, out_w, out_h;
};

// Azure Kinect SDK, src/transformation/mode_specific_calibration.c: the mode tables.
Expected<ModeInfo> DepthMode(int w, int h) {
  if (w == 640 && h == 576) return ModeInfo{1024, 1024, 192, 180, 640, 576};   // NFOV unbinned
  if (w == 320 && h == 288) return ModeInfo{512, 512, 96, 90, 320, 288};       // NFOV 2x2 binned
  if (w == 512 && h == 512) return ModeInfo{512, 512, 0, 0, 512, 512};         // WFOV 2x2 binned
  if (w == 1024 && h == 1024) return ModeInfo{1024, 1024, 0, 0, 1024, 1024};   // WFOV unbinned, passive IR
  return MakeError(ErrorCode::kUnsupported, fmt::format("{} x {} is not an Azure Kinect depth mode", w, h));
}

Expected<ModeInfo> ColorMode(int w, int h) {
  if (w == 1280 && h == 720) return ModeInfo{1280, 960, 0, 120, 1280, 720};
  if (w == 1920 && h == 1080) return ModeInfo{1920, 1440, 0, 180, 1920, 1080};
  if (w == 2560 && h == 1440) return ModeInfo{2560, 1920, 0, 240, 2560, 1440};
  if (w == 2048 && h == 1536) return ModeInfo{2048, 1536, 0, 0, 2048, 1536};
  if (w == 3840 && h == 2160) return ModeInfo{3840, 2880, 0, 360, 3840, 2160};
  if (w == 4096 && h == 3072) return ModeInfo{4096, 3072, 0, 0, 4096, 3072};
  return MakeError(ErrorCode::kUnsupported, fmt::format("{} x {} is not an Azure Kinect colour mode", w, h));
}

struct RawCamera {
  double p[14] = {};  // cx cy fx fy k1 k2 k3 k4 k5 k6 codx cody p2 p1 (normalized, 0-cornered)
  int sensor_w = 0, sensor_h = 0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};

CameraModel ModeCamera(const RawCamera& raw, const ModeInfo& m) {
  CameraModel cam;
  PinholeIntrinsics& k = cam.intrinsics;
  k.width = m.out_w;
  k.height = m.out_h;
  k.fx = raw.p[2] * m.binned_w;
  k.fy = raw.p[3] * m.binned_h;
  k.cx = raw.p[0] * m.binned_w - m.crop_x - 0.5;  // to OpenCV's pixel-centred convention
  k.cy = raw.p[1] * m.binned_h - m.crop_y - 0.5;
  cam.distortion = {raw.p[4], raw.p[5], raw.p[13], raw.p[12], raw.p[6], raw.p[7], raw.p[8], raw.p[9]};
  return cam;
}

}  // namespace

Expected<SensorCalibration> ParseAzureKinectCalibration(std::string_view text, int dw, int dh, int cw, int ch,
                                                        std::string_view source) {
  auto bad = [&](const std::string& what) { return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {}", source, what)); };
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded()) return bad("not valid JSON");
  if (!j.is_object() || !j.contains("CalibrationInformation") || !j["CalibrationInformation"].is_object() ||
      !j["CalibrationInformation"].contains("Cameras") || !j["CalibrationInformation"]["Cameras"].is_array()) {
    return bad("no CalibrationInformation.Cameras");
  }
  RawCamera depth, color;
  bool have_depth = false, have_color = false;
  for (const auto& c : j["CalibrationInformation"]["Cameras"]) {
    if (!c.is_object() || !c.contains("Location") || !c["Location"].is_string()) continue;
    const std::string loc = c["Location"].get<std::string>();
    RawCamera* dst = loc == "CALIBRATION_CameraLocationD0" ? &depth : loc == "CALIBRATION_CameraLocationPV0" ? &color : nullptr;
    if (!dst) continue;
    const auto& in = c.value("Intrinsics", nlohmann::json::object());
    const auto& mp = in.value("ModelParameters", nlohmann::json::array());
    if (!mp.is_array() || mp.size() < 14) return bad(fmt::format("{}: ModelParameters has fewer than 14 values", loc));
    for (std::size_t i = 0; i < 14; ++i) {
      if (!mp[i].is_number() || !std::isfinite(mp[i].get<double>())) return bad(fmt::format("{}: ModelParameters[{}] is not a number", loc, i));
      dst->p[i] = mp[i].get<double>();
    }
    const auto& rt = c.value("Rt", nlohmann::json::object());
    const auto& R = rt.value("Rotation", nlohmann::json::array());
    const auto& t = rt.value("Translation", nlohmann::json::array());
    if (!R.is_array() || R.size() != 9 || !t.is_array() || t.size() != 3) return bad(fmt::format("{}: Rt is not 3x3 + 3", loc));
    for (int i = 0; i < 9; ++i) {
      if (!R[static_cast<std::size_t>(i)].is_number()) return bad(fmt::format("{}: Rt.Rotation[{}] is not a number", loc, i));
      dst->R(i / 3, i % 3) = R[static_cast<std::size_t>(i)].get<double>();
    }
    for (int i = 0; i < 3; ++i) {
      if (!t[static_cast<std::size_t>(i)].is_number()) return bad(fmt::format("{}: Rt.Translation[{}] is not a number", loc, i));
      dst->t(i) = t[static_cast<std::size_t>(i)].get<double>();
    }
    (loc == "CALIBRATION_CameraLocationD0" ? have_depth : have_color) = true;
  }
  if (!have_depth) return bad("no depth camera (CALIBRATION_CameraLocationD0)");
  TELEMESH_ASSIGN_OR_RETURN(ModeInfo dm, DepthMode(dw, dh));
  SensorCalibration s;
  s.name = "azure-kinect";
  s.depth_camera = ModeCamera(depth, dm);
  s.color_camera = s.depth_camera;
  s.depth_units_per_m = 1000.0f;
  if (cw > 0) {
    if (!have_color) return bad("no colour camera (CALIBRATION_CameraLocationPV0)");
    TELEMESH_ASSIGN_OR_RETURN(ModeInfo cm, ColorMode(cw, ch));
    s.color_camera = ModeCamera(color, cm);
    // The depth camera is the reference (its Rt is the identity): the colour camera's Rt maps depth to colour.
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = color.R * depth.R.transpose();
    m.topRightCorner<3, 1>() = color.t - color.R * depth.R.transpose() * depth.t;
    auto T = Transform3d::FromMatrixChecked(m, 1e-4);
    if (!T) return Unexpected(T.error().WithContext(std::string(source) + ": PV0 Rt"));
    s.T_color_depth = *T;
  }
  TELEMESH_RETURN_IF_ERROR(s.depth_camera.Validate());
  TELEMESH_RETURN_IF_ERROR(s.color_camera.Validate());
  return s;
}

#ifndef TELEMESH_HAVE_FFMPEG

bool AzureKinectMkvSupported() { return false; }

Expected<OpenedSource> OpenAzureKinectMkv(const std::filesystem::path& path, const SourceOptions&) {
  return MakeError(ErrorCode::kUnsupported,
                   fmt::format("{}: Azure Kinect .mkv needs FFmpeg (libavformat-dev), which this build lacks", path.string()));
}

#else

namespace {

struct FormatCloser {
  void operator()(AVFormatContext* f) const { avformat_close_input(&f); }
};
using FormatPtr = std::unique_ptr<AVFormatContext, FormatCloser>;
struct PacketFree {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};
using PacketPtr = std::unique_ptr<AVPacket, PacketFree>;

std::string AvError(int rc) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(rc, buf, sizeof buf);
  return buf;
}

struct Tracks {
  int color = -1, depth = -1;
  std::string calibration;
};

Expected<FormatPtr> OpenMkv(const std::filesystem::path& path, Tracks& tracks) {
  // libavformat logs through a process-wide callback; a library must not print, so keep it quiet.
  av_log_set_level(AV_LOG_QUIET);
  AVFormatContext* raw = nullptr;
  const int rc = avformat_open_input(&raw, path.c_str(), nullptr, nullptr);
  if (rc < 0) return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not a readable Matroska file: {}", path.string(), AvError(rc)));
  FormatPtr f(raw);
  for (unsigned i = 0; i < f->nb_streams; ++i) {
    const AVStream* s = f->streams[i];
    const AVDictionaryEntry* title = av_dict_get(s->metadata, "title", nullptr, 0);
    const AVDictionaryEntry* file = av_dict_get(s->metadata, "filename", nullptr, 0);
    const std::string t = title ? title->value : "";
    if (t == "COLOR" && s->codecpar->codec_id == AV_CODEC_ID_MJPEG) tracks.color = static_cast<int>(i);
    if (t == "DEPTH") tracks.depth = static_cast<int>(i);
    if (s->codecpar->codec_type == AVMEDIA_TYPE_ATTACHMENT && file && std::string_view(file->value) == "calibration.json" &&
        s->codecpar->extradata && s->codecpar->extradata_size > 0) {
      tracks.calibration.assign(reinterpret_cast<const char*>(s->codecpar->extradata),
                                static_cast<std::size_t>(s->codecpar->extradata_size));
    }
  }
  if (tracks.depth < 0) return MakeError(ErrorCode::kUnsupported, fmt::format("{}: no DEPTH track (not a k4arecorder file?)", path.string()));
  if (tracks.calibration.empty()) return MakeError(ErrorCode::kNotFound, fmt::format("{}: no calibration.json attachment", path.string()));
  return f;
}

class AzureKinectSource final : public FrameSource {
 public:
  AzureKinectSource(std::filesystem::path path, FormatPtr f, Tracks tracks, Rig rig, std::int64_t frames, bool color)
      : path_(std::move(path)), f_(std::move(f)), tracks_(tracks), rig_(std::move(rig)), frames_(frames),
        load_color_(color), pkt_(av_packet_alloc()) {}

  const Rig& rig() const override { return rig_; }
  std::int64_t size() const override { return frames_; }
  std::string Describe() const override { return fmt::format("Azure Kinect recording {}, {} captures", path_.string(), frames_); }

  Expected<bool> Next(FrameSet& out) override {
    // k4arecorder writes the tracks of one capture with the same timestamp: collect packets until the depth of
    // the next capture begins.
    while (true) {
      const int rc = av_read_frame(f_.get(), pkt_.get());
      if (rc == AVERROR_EOF) break;
      if (rc < 0) return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {}", path_.string(), AvError(rc)));
      const AVStream* s = f_->streams[pkt_->stream_index];
      const std::int64_t t_ns = av_rescale_q(pkt_->pts, s->time_base, AVRational{1, 1'000'000'000});
      const bool is_depth = pkt_->stream_index == tracks_.depth;
      if ((pkt_->flags & AV_PKT_FLAG_CORRUPT) && (is_depth || pkt_->stream_index == tracks_.color)) {
        av_packet_unref(pkt_.get());
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}: packet at {} ns is corrupt or truncated", path_.string(), t_ns));
      }
      const bool is_color = pkt_->stream_index == tracks_.color && load_color_;
      if (is_depth) {
        if (have_depth_) {
          // A new capture began: emit the pending one, keep this depth for the next call.
          Pending next{std::vector<std::uint8_t>(pkt_->data, pkt_->data + pkt_->size), t_ns};
          av_packet_unref(pkt_.get());
          TELEMESH_RETURN_IF_ERROR(Emit(out));
          depth_ = std::move(next);
          have_depth_ = true;
          return true;
        }
        depth_ = {std::vector<std::uint8_t>(pkt_->data, pkt_->data + pkt_->size), t_ns};
        have_depth_ = true;
      } else if (is_color) {
        color_ = {std::vector<std::uint8_t>(pkt_->data, pkt_->data + pkt_->size), t_ns};
        have_color_ = true;
      }
      av_packet_unref(pkt_.get());
    }
    if (!have_depth_) return false;
    TELEMESH_RETURN_IF_ERROR(Emit(out));
    return true;
  }

 private:
  struct Pending {
    std::vector<std::uint8_t> bytes;
    std::int64_t t_ns = 0;
  };

  Status Emit(FrameSet& out) {
    const SensorCalibration& cal = rig_.sensors[0];
    const int w = cal.depth_camera.intrinsics.width, h = cal.depth_camera.intrinsics.height;
    const std::size_t need = static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 2;
    if (depth_.bytes.size() != need) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: depth packet at {} ns has {} bytes, {} x {} b16g needs {}",
                                                        path_.string(), depth_.t_ns, depth_.bytes.size(), w, h, need));
    }
    out.index = index_++;
    out.t_ns = depth_.t_ns;
    out.T_world_rig_gt.reset();
    out.frames.resize(1);
    RGBDFrame& f = out.frames[0];
    f.sensor_id = 0;
    f.t_capture_ns = depth_.t_ns;
    f.depth.units_per_m = 1000.0f;
    f.depth.raw = Image<std::uint16_t>(w, h);
    for (std::size_t i = 0; i < static_cast<std::size_t>(w) * static_cast<std::size_t>(h); ++i) {
      // b16g: big-endian 16-bit depth in millimetres.
      f.depth.raw.data()[i] = static_cast<std::uint16_t>((depth_.bytes[2 * i] << 8) | depth_.bytes[2 * i + 1]);
    }
    f.color = ColorImage();
    f.mask = MaskImage();
    // Colour of the same capture: the same timestamp within half a frame at 30 Hz.
    if (have_color_ && std::llabs(color_.t_ns - depth_.t_ns) <= 16'666'667) {
      auto img = DecodeJpeg(color_.bytes);
      if (!img) return Unexpected(img.error().WithContext(fmt::format("{}: colour at {} ns", path_.string(), color_.t_ns)));
      f.color = std::move(*img);
      const PinholeIntrinsics& ck = cal.color_camera.intrinsics;
      if (f.color.width() != ck.width || f.color.height() != ck.height) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}: colour is {} x {}, the track says {} x {}", path_.string(),
                                                          f.color.width(), f.color.height(), ck.width, ck.height));
      }
      have_color_ = false;
    }
    have_depth_ = false;
    return {};
  }

  std::filesystem::path path_;
  FormatPtr f_;
  Tracks tracks_;
  Rig rig_;
  std::int64_t frames_;
  bool load_color_;
  PacketPtr pkt_;
  Pending depth_, color_;
  bool have_depth_ = false, have_color_ = false;
  std::int64_t index_ = 0;
};

}  // namespace

bool AzureKinectMkvSupported() { return true; }

Expected<OpenedSource> OpenAzureKinectMkv(const std::filesystem::path& path, const SourceOptions& opt) {
  Tracks tracks;
  TELEMESH_ASSIGN_OR_RETURN(FormatPtr f, OpenMkv(path, tracks));
  const AVCodecParameters* dp = f->streams[tracks.depth]->codecpar;
  const int cw = tracks.color >= 0 ? f->streams[tracks.color]->codecpar->width : 0;
  const int ch = tracks.color >= 0 ? f->streams[tracks.color]->codecpar->height : 0;
  TELEMESH_ASSIGN_OR_RETURN(SensorCalibration cal,
                            ParseAzureKinectCalibration(tracks.calibration, dp->width, dp->height, cw, ch,
                                                        path.string() + ": calibration.json"));
  if (opt.intrinsics) cal.depth_camera.intrinsics = *opt.intrinsics;
  // Count the captures (depth packets) and their time span with one pass over the packet index.
  SourceMeta meta;
  meta.format = "azure-kinect-mkv";
  {
    Tracks again;
    TELEMESH_ASSIGN_OR_RETURN(FormatPtr scan, OpenMkv(path, again));
    PacketPtr pkt(av_packet_alloc());
    bool first = true;
    while (av_read_frame(scan.get(), pkt.get()) >= 0) {
      if (pkt->stream_index == again.depth) {
        const std::int64_t t = av_rescale_q(pkt->pts, scan->streams[pkt->stream_index]->time_base, AVRational{1, 1'000'000'000});
        if (first) meta.t_first_ns = t;
        if (!first && t < meta.t_last_ns) {
          return MakeError(ErrorCode::kCorrupt, fmt::format("{}: depth timestamp {} ns goes backwards (previous {} ns)",
                                                            path.string(), t, meta.t_last_ns));
        }
        meta.t_last_ns = t;
        first = false;
        ++meta.frames;
      }
      if (pkt->stream_index == again.color) meta.has_color = true;
      av_packet_unref(pkt.get());
    }
  }
  if (meta.frames == 0) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: no complete depth frame (truncated?)", path.string()));
  }
  meta.has_color = meta.has_color && opt.load_color;
  meta.notes.push_back(fmt::format("depth mode {} x {}, colour {} x {}; intrinsics from the factory calibration "
                                   "(Azure Kinect SDK mode conversion)", dp->width, dp->height, cw, ch));
  meta.notes.push_back("colour is not registered to depth: T_color_depth holds the factory extrinsics");
  Rig rig;
  rig.sensors.push_back(cal);
  TELEMESH_RETURN_IF_ERROR(rig.Validate());
  OpenedSource out;
  out.meta = std::move(meta);
  out.source = std::make_unique<AzureKinectSource>(path, std::move(f), tracks, std::move(rig), out.meta.frames, opt.load_color);
  return out;
}

#endif

}  // namespace telemesh::io
