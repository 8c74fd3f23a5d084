// Azure Kinect recordings (k4arecorder .mkv): MJPEG colour, b16g depth (big-endian 16-bit mm), b16g
// IR, the IMU track (accelerometer and gyro samples) and the factory calibration attachment. The
// demuxer is FFmpeg's libavformat (optional: built when libavformat-dev is present; `telemesh
// --version` lists the feature "azure-kinect-mkv").
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {

// The factory calibration JSON (calibration.json, or the .mkv attachment) as one SensorCalibration
// for the given depth and colour modes, which are named by their output resolutions (depth 640x576
// = NFOV unbinned, 320x288 = NFOV 2x2 binned, 512x512 = WFOV 2x2 binned, 1024x1024 = WFOV unbinned;
// colour 1280x720 ... 4096x3072). The normalized Brown-Conrady intrinsics are made mode-specific
// the way the Azure Kinect SDK does (scale to the binned calibration image, subtract the crop
// offset, then -0.5 px to pixel-centred coordinates); T_color_depth is the colour camera's Rt
// (metres). color_width == 0 leaves the colour camera equal to depth.
Expected<SensorCalibration> ParseAzureKinectCalibration(
    std::string_view json, int depth_width, int depth_height, int color_width, int color_height,
    std::string_view source_name = "calibration.json");

// Whether this build reads .mkv recordings.
bool AzureKinectMkvSupported();

// One sample of the IMU track, as k4arecorder stores it (40 bytes: acc_timestamp_ns u64, acc xyz
// f32, gyro_timestamp_ns u64, gyro xyz f32). Times are the device clock in ns; axes are the IMU's
// own (calibration.json holds its extrinsics).
struct ImuSample {
  std::int64_t acc_t_ns = 0;
  Eigen::Vector3f acc_m_s2 = Eigen::Vector3f::Zero();
  std::int64_t gyro_t_ns = 0;
  Eigen::Vector3f gyro_rad_s = Eigen::Vector3f::Zero();
};

// Parses one IMU block: a whole number of 40-byte samples. Errors name `source_name` and the size.
Expected<std::vector<ImuSample>> ParseAzureKinectImuBlock(std::span<const std::uint8_t> bytes,
                                                          std::string_view source_name);

// A k4arecorder .mkv as a FrameSource (depth in mm, colour decoded from MJPEG, t from the packet
// times), plus the IR image and IMU samples of each capture. Thread-safety: one caller at a time.
class AzureKinectSource final : public FrameSource {
 public:
  // Opening scans the packet index once to count the captures. kUnsupported when the build has no
  // FFmpeg.
  static Expected<std::unique_ptr<AzureKinectSource>> Open(const std::filesystem::path& path,
                                                           const SourceOptions& options,
                                                           SourceMeta* meta = nullptr);
  ~AzureKinectSource() override;

  const Rig& rig() const override;
  Expected<bool> Next(FrameSet& out) override;
  std::int64_t size() const override;
  std::string Describe() const override;

  bool has_ir() const;
  // The 16-bit IR image of the capture Next() last returned (depth-sized); empty when the capture
  // has none.
  const Image<std::uint16_t>& ir() const;
  // The IMU samples of the blocks read since the previous Next() (file order).
  const std::vector<ImuSample>& imu() const;

  struct Impl;

 private:
  explicit AzureKinectSource(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// AzureKinectSource::Open as an OpenedSource (for OpenSource).
Expected<OpenedSource> OpenAzureKinectMkv(const std::filesystem::path& path,
                                          const SourceOptions& options);

}  // namespace telemesh::io
