#include "telemesh/io/openni2.hpp"

#include <cmath>
#include <cstring>
#include <memory>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"

#ifdef TELEMESH_HAVE_OPENNI2
#include <OpenNI.h>
#endif

namespace telemesh::io {

#ifndef TELEMESH_HAVE_OPENNI2

bool OpenNi2Supported() { return false; }

Expected<OpenedSource> OpenOpenNi2(const std::string& uri, bool is_file, const SourceOptions&) {
  return MakeError(
      ErrorCode::kUnsupported,
      fmt::format("{}: this build has no OpenNI2 support (libopenni2-dev was not found when it was "
                  "built), so {} cannot be read",
                  uri.empty() ? "openni2://" : uri,
                  is_file ? "OpenNI2 .oni recordings" : "OpenNI2 devices"));
}

#else

namespace {

// OpenNI2's last error, without the tabs and newlines it wraps around it.
std::string OniError() {
  std::string e = openni::OpenNI::getExtendedError();
  const auto b = e.find_first_not_of(" \t\r\n");
  const auto l = e.find_last_not_of(" \t\r\n");
  return b == std::string::npos ? std::string("no details") : e.substr(b, l - b + 1);
}

// OpenNI2 keeps process-wide state: initialize once, never shut down (shutting down unloads the
// drivers, which keep what they allocated while enumerating devices until the process ends).
Status InitOnce() {
  static const openni::Status rc = openni::OpenNI::initialize();
  if (rc != openni::STATUS_OK) {
    return MakeError(ErrorCode::kIo, fmt::format("openni2: cannot initialize: {}", OniError()));
  }
  return {};
}

PinholeIntrinsics FromFov(int w, int h, float hfov, float vfov) {
  PinholeIntrinsics k;
  k.width = w;
  k.height = h;
  k.fx = 0.5 * w / std::tan(0.5 * static_cast<double>(hfov));
  k.fy = 0.5 * h / std::tan(0.5 * static_cast<double>(vfov));
  k.cx = 0.5 * (w - 1);
  k.cy = 0.5 * (h - 1);
  return k;
}

class OpenNi2Source final : public FrameSource {
 public:
  OpenNi2Source(std::string name, bool is_file) : name_(std::move(name)), is_file_(is_file) {}
  ~OpenNi2Source() override {
    depth_.stop();
    color_.stop();
    depth_.destroy();
    color_.destroy();
    device_.close();
  }

  Status Open() {
    TELEMESH_RETURN_IF_ERROR(InitOnce());
    const char* uri = is_file_ || !name_.empty() ? name_.c_str() : openni::ANY_DEVICE;
    if (device_.open(uri) != openni::STATUS_OK) {
      const std::string why = OniError();
      if (is_file_) {
        return MakeError(
            ErrorCode::kCorrupt,
            fmt::format("{}: not a readable OpenNI2 .oni recording (openni2: {})", name_, why));
      }
      return MakeError(
          ErrorCode::kNotFound,
          fmt::format("openni2://{}: no OpenNI2 device could be opened (openni2: {})", name_, why));
    }
    if (depth_.create(device_, openni::SENSOR_DEPTH) != openni::STATUS_OK) {
      return MakeError(ErrorCode::kUnsupported,
                       fmt::format("{}: openni2: no depth stream: {}", Label(), OniError()));
    }
    has_color_ = device_.hasSensor(openni::SENSOR_COLOR) &&
                 color_.create(device_, openni::SENSOR_COLOR) == openni::STATUS_OK;
    if (has_color_ &&
        device_.isImageRegistrationModeSupported(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR)) {
      registered_ = device_.setImageRegistrationMode(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR) ==
                    openni::STATUS_OK;
    }
    if (openni::PlaybackControl* pc = device_.getPlaybackControl()) {
      pc->setRepeatEnabled(false);
      pc->setSpeed(-1.0f);  // "manual": one frame per read, none dropped; ReplaySource paces it
      frames_ = pc->getNumberOfFrames(depth_);
    }
    if (depth_.start() != openni::STATUS_OK ||
        (has_color_ && color_.start() != openni::STATUS_OK)) {
      return MakeError(ErrorCode::kIo, fmt::format("{}: openni2: cannot start the streams: {}",
                                                   Label(), OniError()));
    }
    const openni::VideoMode dm = depth_.getVideoMode();
    SensorCalibration s;
    s.name = "openni2";
    s.depth_units_per_m = 1000.0f;
    s.depth_camera.intrinsics =
        FromFov(dm.getResolutionX(), dm.getResolutionY(), depth_.getHorizontalFieldOfView(),
                depth_.getVerticalFieldOfView());
    s.color_camera = s.depth_camera;
    if (has_color_) {
      const openni::VideoMode cm = color_.getVideoMode();
      s.color_camera.intrinsics =
          FromFov(cm.getResolutionX(), cm.getResolutionY(), color_.getHorizontalFieldOfView(),
                  color_.getVerticalFieldOfView());
    }
    rig_.sensors.push_back(s);
    return rig_.Validate();
  }

  const Rig& rig() const override { return rig_; }
  std::int64_t size() const override { return is_file_ ? frames_ : -1; }
  std::string Describe() const override {
    return fmt::format("OpenNI2 {} {}{}", is_file_ ? "recording" : "device", Label(),
                       registered_ ? ", colour registered to depth" : "");
  }
  bool registered() const { return registered_; }
  bool has_color() const { return has_color_; }

  Expected<bool> Next(FrameSet& out) override {
    if (is_file_ && index_ >= frames_) return false;
    openni::VideoFrameRef d;
    if (depth_.readFrame(&d) != openni::STATUS_OK || !d.isValid()) {
      if (is_file_) return false;
      return MakeError(ErrorCode::kIo, fmt::format("{}: openni2: cannot read a depth frame: {}",
                                                   Label(), OniError()));
    }
    const SensorCalibration& cal = rig_.sensors[0];
    const int w = d.getWidth(), h = d.getHeight();
    if (w != cal.depth_camera.intrinsics.width || h != cal.depth_camera.intrinsics.height ||
        d.getStrideInBytes() < w * 2 || d.getDataSize() < d.getStrideInBytes() * h) {
      return MakeError(
          ErrorCode::kCorrupt,
          fmt::format("{}: openni2: depth frame {} is {} x {} (stride {}, {} bytes), "
                      "the stream says {} x {}",
                      Label(), index_, w, h, d.getStrideInBytes(), d.getDataSize(),
                      cal.depth_camera.intrinsics.width, cal.depth_camera.intrinsics.height));
    }
    out.index = index_++;
    out.t_ns =
        static_cast<std::int64_t>(d.getTimestamp()) * 1000;  // OpenNI2 timestamps are microseconds
    out.T_world_rig_gt.reset();
    out.frames.resize(1);
    RGBDFrame& f = out.frames[0];
    f.sensor_id = 0;
    f.t_capture_ns = out.t_ns;
    f.depth.units_per_m = 1000.0f;
    f.depth.raw.Resize(w, h);
    const bool um100 = d.getVideoMode().getPixelFormat() == openni::PIXEL_FORMAT_DEPTH_100_UM;
    const auto* base = static_cast<const std::uint8_t*>(d.getData());
    for (int y = 0; y < h; ++y) {
      const auto* row = reinterpret_cast<const std::uint16_t*>(
          base + static_cast<std::ptrdiff_t>(y) * d.getStrideInBytes());
      std::uint16_t* dst = f.depth.raw.Row(y).data();
      for (int x = 0; x < w; ++x) dst[x] = um100 ? static_cast<std::uint16_t>(row[x] / 10) : row[x];
    }
    f.color = ColorImage();
    f.mask = MaskImage();
    if (has_color_) {
      openni::VideoFrameRef c;
      if (color_.readFrame(&c) == openni::STATUS_OK && c.isValid() &&
          c.getVideoMode().getPixelFormat() == openni::PIXEL_FORMAT_RGB888) {
        const int cw = c.getWidth(), ch = c.getHeight();
        if (cw != cal.color_camera.intrinsics.width || ch != cal.color_camera.intrinsics.height ||
            c.getStrideInBytes() < cw * 3 || c.getDataSize() < c.getStrideInBytes() * ch) {
          return MakeError(
              ErrorCode::kCorrupt,
              fmt::format("{}: openni2: colour frame is {} x {}, the stream says {} x {}", Label(),
                          cw, ch, cal.color_camera.intrinsics.width,
                          cal.color_camera.intrinsics.height));
        }
        f.color.Resize(cw, ch);
        const auto* cb = static_cast<const std::uint8_t*>(c.getData());
        for (int y = 0; y < ch; ++y) {
          std::memcpy(f.color.Row(y).data(),
                      cb + static_cast<std::ptrdiff_t>(y) * c.getStrideInBytes(),
                      static_cast<std::size_t>(cw) * 3);
        }
      }
    }
    return true;
  }

 private:
  std::string Label() const { return is_file_ ? name_ : fmt::format("openni2://{}", name_); }

  std::string name_;
  bool is_file_;
  openni::Device device_;
  openni::VideoStream depth_, color_;
  bool has_color_ = false, registered_ = false;
  std::int64_t frames_ = 0, index_ = 0;
  Rig rig_;
};

}  // namespace

bool OpenNi2Supported() { return true; }

Expected<OpenedSource> OpenOpenNi2(const std::string& uri, bool is_file,
                                   const SourceOptions& options) {
  if (is_file && !IsFile(uri)) {
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no such OpenNI2 .oni file", uri));
  }
  auto src = std::make_unique<OpenNi2Source>(uri, is_file);
  TELEMESH_RETURN_IF_ERROR(src->Open());
  OpenedSource out;
  out.meta.format = "openni2";
  out.meta.frames = src->size() < 0 ? 0 : src->size();
  out.meta.has_color = src->has_color() && options.load_color;
  out.meta.notes.push_back(
      "intrinsics from the streams' fields of view (principal point at the centre)");
  if (src->registered()) out.meta.notes.push_back("colour is registered to depth by the device");
  out.source = std::move(src);
  return out;
}

#endif

}  // namespace telemesh::io
