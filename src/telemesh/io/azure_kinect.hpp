// Azure Kinect recordings (k4arecorder .mkv): MJPEG colour, b16g depth (big-endian 16-bit mm) and the factory
// calibration attachment. The demuxer is FFmpeg's libavformat (optional: built when libavformat-dev is present;
// `telemesh --version` lists the feature "azure-kinect-mkv").
#pragma once

#include <filesystem>
#include <string_view>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {

// The factory calibration JSON (calibration.json, or the .mkv attachment) as one SensorCalibration for the given
// depth and colour modes, which are named by their output resolutions (depth 640x576 = NFOV unbinned, 320x288 =
// NFOV 2x2 binned, 512x512 = WFOV 2x2 binned, 1024x1024 = WFOV unbinned; colour 1280x720 ... 4096x3072). The
// normalized Brown-Conrady intrinsics are made mode-specific the way the Azure Kinect SDK does (scale to the
// binned calibration image, subtract the crop offset, then -0.5 px to pixel-centred coordinates);
// T_color_depth is the colour camera's Rt (metres). color_width == 0 leaves the colour camera equal to depth.
Expected<SensorCalibration> ParseAzureKinectCalibration(std::string_view json, int depth_width, int depth_height,
                                                        int color_width, int color_height,
                                                        std::string_view source_name = "calibration.json");

// Whether this build reads .mkv recordings.
bool AzureKinectMkvSupported();

// Opens a k4arecorder .mkv as a FrameSource (depth in mm, colour decoded from MJPEG, t from the packet times).
// Opening scans the packet index once to count the captures. kUnsupported when the build has no FFmpeg.
Expected<OpenedSource> OpenAzureKinectMkv(const std::filesystem::path& path, const SourceOptions& options);

}  // namespace telemesh::io
