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
  if (w == 640 && h == 576) return ModeInfo{1024, 1024, 192, 180, 640, 576};  // NFOV unbinned
  if (w == 320 && h == 288) return ModeInfo{512, 512, 96, 90, 320, 288};      // NFOV 2x2 binned
  if (w == 512 && h == 512) return ModeInfo{512, 512, 0, 0, 512, 512};        // WFOV 2x2 binned
  if (w == 1024 && h == 1024)
    return ModeInfo{1024, 1024, 0, 0, 1024, 1024};  // WFOV unbinned, passive IR
  return MakeError(ErrorCode::kUnsupported,
                   fmt::format("{} x {} is not an Azure Kinect depth mode", w, h));
}

Expected<ModeInfo> ColorMode(int w, int h) {
  if (w == 1280 && h == 720) return ModeInfo{1280, 960, 0, 120, 1280, 720};
  if (w == 1920 && h == 1080) return ModeInfo{1920, 1440, 0, 180, 1920, 1080};
  if (w == 2560 && h == 1440) return ModeInfo{2560, 1920, 0, 240, 2560, 1440};
  if (w == 2048 && h == 1536) return ModeInfo{2048, 1536, 0, 0, 2048, 1536};
  if (w == 3840 && h == 2160) return ModeInfo{3840, 2880, 0, 360, 3840, 2160};
  if (w == 4096 && h == 3072) return ModeInfo{4096, 3072, 0, 0, 4096, 3072};
  return MakeError(ErrorCode::kUnsupported,
                   fmt::format("{} x {} is not an Azure Kinect colour mode", w, h));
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
  cam.distortion = {raw.p[4], raw.p[5], raw.p[13], raw.p[12],
                    raw.p[6], raw.p[7], raw.p[8],  raw.p[9]};
  return cam;
}

}  // namespace

Expected<SensorCalibration> ParseAzureKinectCalibration(std::string_view text, int dw, int dh,
                                                        int cw, int ch, std::string_view source) {
  auto bad = [&](const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {}", source, what));
  };
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded()) return bad("not valid JSON");
  if (!j.is_object() || !j.contains("CalibrationInformation") ||
      !j["CalibrationInformation"].is_object() ||
      !j["CalibrationInformation"].contains("Cameras") ||
      !j["CalibrationInformation"]["Cameras"].is_array()) {
    return bad("no CalibrationInformation.Cameras");
  }
  RawCamera depth, color;
  bool have_depth = false, have_color = false;
  for (const auto& c : j["CalibrationInformation"]["Cameras"]) {
    if (!c.is_object() || !c.contains("Location") || !c["Location"].is_string()) continue;
    const std::string loc = c["Location"].get<std::string>();
    RawCamera* dst = loc == "CALIBRATION_CameraLocationD0"    ? &depth
                     : loc == "CALIBRATION_CameraLocationPV0" ? &color
                                                              : nullptr;
    if (!dst) continue;
    const auto& in = c.value("Intrinsics", nlohmann::json::object());
    const auto& mp = in.value("ModelParameters", nlohmann::json::array());
    if (!mp.is_array() || mp.size() < 14)
      return bad(fmt::format("{}: ModelParameters has fewer than 14 values", loc));
    for (std::size_t i = 0; i < 14; ++i) {
      if (!mp[i].is_number() || !std::isfinite(mp[i].get<double>()))
        return bad(fmt::format("{}: ModelParameters[{}] is not a number", loc, i));
      dst->p[i] = mp[i].get<double>();
    }
    const auto& rt = c.value("Rt", nlohmann::json::object());
    const auto& R = rt.value("Rotation", nlohmann::json::array());
    const auto& t = rt.value("Translation", nlohmann::json::array());
    if (!R.is_array() || R.size() != 9 || !t.is_array() || t.size() != 3)
      return bad(fmt::format("{}: Rt is not 3x3 + 3", loc));
    for (int i = 0; i < 9; ++i) {
      if (!R[static_cast<std::size_t>(i)].is_number())
        return bad(fmt::format("{}: Rt.Rotation[{}] is not a number", loc, i));
      dst->R(i / 3, i % 3) = R[static_cast<std::size_t>(i)].get<double>();
    }
    for (int i = 0; i < 3; ++i) {
      if (!t[static_cast<std::size_t>(i)].is_number())
        return bad(fmt::format("{}: Rt.Translation[{}] is not a number", loc, i));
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
    // The depth camera is the reference (its Rt is the identity): the colour camera's Rt maps depth
    // to colour.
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

Expected<std::vector<ImuSample>> ParseAzureKinectImuBlock(std::span<const std::uint8_t> bytes,
                                                          std::string_view source_name) {
  constexpr std::size_t kSample = 40;
  if (bytes.empty() || bytes.size() % kSample != 0) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: IMU block of {} bytes is not a whole number of {}-byte "
                                 "samples",
                                 source_name, bytes.size(), kSample));
  }
  std::vector<ImuSample> out(bytes.size() / kSample);
  auto u64 = [](const std::uint8_t* p) {
    std::uint64_t v = 0;
    for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
    return v;
  };
  auto f32 = [](const std::uint8_t* p) {
    float v;
    std::memcpy(&v, p, 4);  // little-endian, as k4arecorder writes it on x86 and ARM
    return v;
  };
  for (std::size_t k = 0; k < out.size(); ++k) {
    const std::uint8_t* p = bytes.data() + k * kSample;
    ImuSample& s = out[k];
    s.acc_t_ns = static_cast<std::int64_t>(u64(p));
    s.acc_m_s2 = {f32(p + 8), f32(p + 12), f32(p + 16)};
    s.gyro_t_ns = static_cast<std::int64_t>(u64(p + 20));
    s.gyro_rad_s = {f32(p + 28), f32(p + 32), f32(p + 36)};
  }
  return out;
}

#ifndef TELEMESH_HAVE_FFMPEG

struct AzureKinectSource::Impl {
  Rig rig;
  Image<std::uint16_t> ir;
  std::vector<ImuSample> imu;
};

bool AzureKinectMkvSupported() { return false; }

Expected<std::unique_ptr<AzureKinectSource>> AzureKinectSource::Open(
    const std::filesystem::path& path, const SourceOptions&, SourceMeta*) {
  return MakeError(
      ErrorCode::kUnsupported,
      fmt::format("{}: Azure Kinect .mkv needs FFmpeg (libavformat-dev), which this build lacks",
                  path.string()));
}
AzureKinectSource::AzureKinectSource(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
AzureKinectSource::~AzureKinectSource() = default;
const Rig& AzureKinectSource::rig() const { return impl_->rig; }
Expected<bool> AzureKinectSource::Next(FrameSet&) { return false; }
std::int64_t AzureKinectSource::size() const { return 0; }
std::string AzureKinectSource::Describe() const { return "Azure Kinect recording (not built)"; }
bool AzureKinectSource::has_ir() const { return false; }
const Image<std::uint16_t>& AzureKinectSource::ir() const { return impl_->ir; }
const std::vector<ImuSample>& AzureKinectSource::imu() const { return impl_->imu; }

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
  int color = -1, depth = -1, ir = -1, imu = -1;
  std::string calibration;
};

Expected<FormatPtr> OpenMkv(const std::filesystem::path& path, Tracks& tracks) {
  // libavformat logs through a process-wide callback; a library must not print, so keep it quiet.
  av_log_set_level(AV_LOG_QUIET);
  AVFormatContext* raw = nullptr;
  const int rc = avformat_open_input(&raw, path.c_str(), nullptr, nullptr);
  if (rc < 0)
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not a readable Matroska file: {}",
                                                      path.string(), AvError(rc)));
  FormatPtr f(raw);
  for (unsigned i = 0; i < f->nb_streams; ++i) {
    const AVStream* s = f->streams[i];
    const AVDictionaryEntry* title = av_dict_get(s->metadata, "title", nullptr, 0);
    const AVDictionaryEntry* file = av_dict_get(s->metadata, "filename", nullptr, 0);
    const std::string t = title ? title->value : "";
    if (t == "COLOR" && s->codecpar->codec_id == AV_CODEC_ID_MJPEG)
      tracks.color = static_cast<int>(i);
    if (t == "DEPTH") tracks.depth = static_cast<int>(i);
    if (t == "IR") tracks.ir = static_cast<int>(i);
    if (t == "IMU") tracks.imu = static_cast<int>(i);
    if (s->codecpar->codec_type == AVMEDIA_TYPE_ATTACHMENT && file &&
        std::string_view(file->value) == "calibration.json" && s->codecpar->extradata &&
        s->codecpar->extradata_size > 0) {
      tracks.calibration.assign(reinterpret_cast<const char*>(s->codecpar->extradata),
                                static_cast<std::size_t>(s->codecpar->extradata_size));
    }
  }
  if (tracks.depth < 0)
    return MakeError(ErrorCode::kUnsupported,
                     fmt::format("{}: no DEPTH track (not a k4arecorder file?)", path.string()));
  if (tracks.calibration.empty())
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("{}: no calibration.json attachment", path.string()));
  return f;
}

struct Pending {
  std::vector<std::uint8_t> bytes;
  std::int64_t t_ns = 0;
};

// b16g: big-endian 16-bit pixels, exactly width x height x 2 bytes.
Status DecodeB16g(const Pending& p, int w, int h, const char* what,
                  const std::filesystem::path& path, Image<std::uint16_t>& out) {
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  if (p.bytes.size() != 2 * n) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: {} packet at {} ns has {} bytes, {} x {} b16g needs {}",
                                 path.string(), what, p.t_ns, p.bytes.size(), w, h, 2 * n));
  }
  out.Resize(w, h);
  for (std::size_t i = 0; i < n; ++i) {
    out.data()[i] = static_cast<std::uint16_t>((p.bytes[2 * i] << 8) | p.bytes[2 * i + 1]);
  }
  return {};
}

}  // namespace

struct AzureKinectSource::Impl {
  std::filesystem::path path;
  FormatPtr f;
  Tracks tracks;
  Rig rig;
  std::int64_t frames = 0;
  bool load_color = true;
  PacketPtr pkt{av_packet_alloc()};
  Pending depth, color, ir_bytes;
  bool have_depth = false, have_color = false, have_ir = false;
  std::int64_t index = 0;
  Image<std::uint16_t> ir;
  std::vector<ImuSample> imu;

  Status Emit(FrameSet& out) {
    const SensorCalibration& cal = rig.sensors[0];
    const int w = cal.depth_camera.intrinsics.width, h = cal.depth_camera.intrinsics.height;
    out.index = index++;
    out.t_ns = depth.t_ns;
    out.T_world_rig_gt.reset();
    out.frames.resize(1);
    RGBDFrame& fr = out.frames[0];
    fr.sensor_id = 0;
    fr.t_capture_ns = depth.t_ns;
    fr.depth.units_per_m = 1000.0f;
    TELEMESH_RETURN_IF_ERROR(DecodeB16g(depth, w, h, "depth", path, fr.depth.raw));
    fr.color = ColorImage();
    fr.mask = MaskImage();
    // IR and colour of the same capture: the same timestamp within half a frame at 30 Hz.
    ir = Image<std::uint16_t>();
    if (have_ir && std::llabs(ir_bytes.t_ns - depth.t_ns) <= 16'666'667) {
      TELEMESH_RETURN_IF_ERROR(DecodeB16g(ir_bytes, w, h, "IR", path, ir));
      have_ir = false;
    }
    if (have_color && std::llabs(color.t_ns - depth.t_ns) <= 16'666'667) {
      auto img = DecodeJpeg(color.bytes);
      if (!img)
        return Unexpected(
            img.error().WithContext(fmt::format("{}: colour at {} ns", path.string(), color.t_ns)));
      fr.color = std::move(*img);
      const PinholeIntrinsics& ck = cal.color_camera.intrinsics;
      if (fr.color.width() != ck.width || fr.color.height() != ck.height) {
        return MakeError(ErrorCode::kCorrupt,
                         fmt::format("{}: colour is {} x {}, the track says {} x {}", path.string(),
                                     fr.color.width(), fr.color.height(), ck.width, ck.height));
      }
      have_color = false;
    }
    have_depth = false;
    return {};
  }
};

AzureKinectSource::AzureKinectSource(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
AzureKinectSource::~AzureKinectSource() = default;
const Rig& AzureKinectSource::rig() const { return impl_->rig; }
std::int64_t AzureKinectSource::size() const { return impl_->frames; }
std::string AzureKinectSource::Describe() const {
  return fmt::format("Azure Kinect recording {}, {} captures", impl_->path.string(), impl_->frames);
}
bool AzureKinectSource::has_ir() const { return impl_->tracks.ir >= 0; }
const Image<std::uint16_t>& AzureKinectSource::ir() const { return impl_->ir; }
const std::vector<ImuSample>& AzureKinectSource::imu() const { return impl_->imu; }

Expected<bool> AzureKinectSource::Next(FrameSet& out) {
  Impl& m = *impl_;
  std::vector<ImuSample> imu;  // the samples of this capture, handed over when it is emitted
  // k4arecorder writes the tracks of one capture with the same timestamp: collect packets until the
  // depth of the next capture begins.
  while (true) {
    const int rc = av_read_frame(m.f.get(), m.pkt.get());
    if (rc == AVERROR_EOF) break;
    if (rc < 0)
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {}", m.path.string(), AvError(rc)));
    const AVPacket& p = *m.pkt;
    const AVStream* s = m.f->streams[p.stream_index];
    const std::int64_t t_ns = av_rescale_q(p.pts, s->time_base, AVRational{1, 1'000'000'000});
    const bool is_depth = p.stream_index == m.tracks.depth;
    const bool is_color = p.stream_index == m.tracks.color && m.load_color;
    const bool is_ir = p.stream_index == m.tracks.ir;
    if ((p.flags & AV_PKT_FLAG_CORRUPT) && (is_depth || is_color || is_ir)) {
      av_packet_unref(m.pkt.get());
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("{}: packet at {} ns is corrupt or truncated", m.path.string(), t_ns));
    }
    Pending bytes{std::vector<std::uint8_t>(p.data, p.data + p.size), t_ns};
    if (p.stream_index == m.tracks.imu) {
      auto block = ParseAzureKinectImuBlock(bytes.bytes, m.path.string());
      av_packet_unref(m.pkt.get());
      if (!block) return Unexpected(std::move(block).error());
      imu.insert(imu.end(), block->begin(), block->end());
      continue;
    }
    av_packet_unref(m.pkt.get());
    if (is_depth) {
      if (m.have_depth) {
        // A new capture began: emit the pending one, keep this depth for the next call.
        TELEMESH_RETURN_IF_ERROR(m.Emit(out));
        m.imu = std::move(imu);
        m.depth = std::move(bytes);
        m.have_depth = true;
        return true;
      }
      m.depth = std::move(bytes);
      m.have_depth = true;
    } else if (is_color) {
      m.color = std::move(bytes);
      m.have_color = true;
    } else if (is_ir) {
      m.ir_bytes = std::move(bytes);
      m.have_ir = true;
    }
  }
  if (!m.have_depth) {
    m.imu = std::move(imu);
    return false;
  }
  TELEMESH_RETURN_IF_ERROR(m.Emit(out));
  m.imu = std::move(imu);
  return true;
}

bool AzureKinectMkvSupported() { return true; }

Expected<std::unique_ptr<AzureKinectSource>> AzureKinectSource::Open(
    const std::filesystem::path& path, const SourceOptions& opt, SourceMeta* meta_out) {
  Tracks tracks;
  TELEMESH_ASSIGN_OR_RETURN(FormatPtr f, OpenMkv(path, tracks));
  const AVCodecParameters* dp = f->streams[tracks.depth]->codecpar;
  const int cw = tracks.color >= 0 ? f->streams[tracks.color]->codecpar->width : 0;
  const int ch = tracks.color >= 0 ? f->streams[tracks.color]->codecpar->height : 0;
  TELEMESH_ASSIGN_OR_RETURN(
      SensorCalibration cal,
      ParseAzureKinectCalibration(tracks.calibration, dp->width, dp->height, cw, ch,
                                  path.string() + ": calibration.json"));
  if (opt.intrinsics) cal.depth_camera.intrinsics = *opt.intrinsics;
  // Count the captures (depth packets) and their time span with one pass over the packet index.
  SourceMeta meta;
  meta.format = "azure-kinect-mkv";
  std::int64_t imu_bytes = 0;
  {
    Tracks again;
    TELEMESH_ASSIGN_OR_RETURN(FormatPtr scan, OpenMkv(path, again));
    PacketPtr pkt(av_packet_alloc());
    bool first = true;
    while (av_read_frame(scan.get(), pkt.get()) >= 0) {
      if (pkt->stream_index == again.depth) {
        const std::int64_t t = av_rescale_q(pkt->pts, scan->streams[pkt->stream_index]->time_base,
                                            AVRational{1, 1'000'000'000});
        if (first) meta.t_first_ns = t;
        if (!first && t < meta.t_last_ns) {
          return MakeError(ErrorCode::kCorrupt,
                           fmt::format("{}: depth timestamp {} ns goes backwards (previous {} ns)",
                                       path.string(), t, meta.t_last_ns));
        }
        meta.t_last_ns = t;
        first = false;
        ++meta.frames;
      }
      if (pkt->stream_index == again.color) meta.has_color = true;
      if (pkt->stream_index == again.imu) imu_bytes += pkt->size;
      av_packet_unref(pkt.get());
    }
  }
  if (meta.frames == 0) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: no complete depth frame (truncated?)", path.string()));
  }
  meta.has_color = meta.has_color && opt.load_color;
  meta.notes.push_back(
      fmt::format("depth mode {} x {}, colour {} x {}; intrinsics from the factory calibration "
                  "(Azure Kinect SDK mode conversion)",
                  dp->width, dp->height, cw, ch));
  meta.notes.push_back(
      "colour is not registered to depth: T_color_depth holds the factory extrinsics");
  meta.notes.push_back(
      fmt::format("IR track: {}; IMU track: {}", tracks.ir >= 0 ? "yes (16-bit)" : "no",
                  tracks.imu >= 0 ? fmt::format("{} samples", imu_bytes / 40) : "no"));
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->f = std::move(f);
  impl->tracks = tracks;
  impl->rig.sensors.push_back(cal);
  TELEMESH_RETURN_IF_ERROR(impl->rig.Validate());
  impl->frames = meta.frames;
  impl->load_color = opt.load_color;
  if (meta_out) *meta_out = std::move(meta);
  return std::unique_ptr<AzureKinectSource>(new AzureKinectSource(std::move(impl)));
}

#endif

Expected<OpenedSource> OpenAzureKinectMkv(const std::filesystem::path& path,
                                          const SourceOptions& options) {
  OpenedSource out;
  TELEMESH_ASSIGN_OR_RETURN(out.source, AzureKinectSource::Open(path, options, &out.meta));
  return out;
}

}  // namespace telemesh::io
