// The RGB-D dataset layouts behind OpenSource (source.hpp), one opener per layout. docs/formats.md
// describes each layout and the conventions applied (pose direction, depth scale, default
// intrinsics).
#pragma once

#include <filesystem>
#include <string_view>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {

// A source that can read any of its frame sets by index (every dataset layout here, and the rig
// folder), so `telemesh info` can sample depth without decoding the whole sequence.
class IndexedSource : public FrameSource {
 public:
  virtual Status Read(std::size_t i, FrameSet& out) const = 0;
};

// TUM RGB-D: rgb.txt, depth.txt (associated by nearest timestamp), groundtruth.txt (interpolated).
// Also the ICL-NUIM TUM-compatible layout (associations.txt + *.gt.freiburg) when `icl_nuim` is
// set.
Expected<OpenedSource> OpenTumFolder(const std::filesystem::path& dir, const SourceOptions& options,
                                     bool icl_nuim);
// 7-Scenes: frame-XXXXXX.{color.jpg|color.png, depth.png, pose.txt} + camera-intrinsics.txt.
Expected<OpenedSource> Open7ScenesFolder(const std::filesystem::path& dir,
                                         const SourceOptions& options);
// Redwood / Open3D: color/ (or image/, rgb/), depth/, optional trajectory.log, rgbd.match and
// camera JSON.
Expected<OpenedSource> OpenRedwoodFolder(const std::filesystem::path& dir,
                                         const SourceOptions& options);
// ICL-NUIM as slambook2 ships it: color/N.png, depth/N.png (scale 5000), pose.txt (tx ty tz qx qy
// qz qw).
Expected<OpenedSource> OpenIclPoseFolder(const std::filesystem::path& dir,
                                         const SourceOptions& options);
// Per-frame OpenCV XML cameras: NNNN.jpg, NNNN_depth.png, NNNN_mask.jpg, NNNN_camera.xml
// (uva_kinect_person_360).
Expected<OpenedSource> OpenOpenCvXmlFolder(const std::filesystem::path& dir,
                                           const SourceOptions& options);
// PCL's ImageGrabber folder (pcl_openni_image recordings): frame_<timestamp>_depth.tiff (or .tif,
// .png, .pgm; 16-bit mm) and optional frame_<timestamp>_rgb.{tiff,png,jpg,ppm}; PCL's default
// intrinsics (525 at 640 px wide, principal point at the centre).
Expected<OpenedSource> OpenPclImageGrabberFolder(const std::filesystem::path& dir,
                                                 const SourceOptions& options);
// An organized PCD (height > 1) as one RGB-D frame, intrinsics estimated from the points.
Expected<OpenedSource> OpenOrganizedPcd(const std::filesystem::path& path,
                                        const SourceOptions& options);

// One OpenCV FileStorage XML camera: `intrinsic` (3x3), optional distortion
// (`distortion`/`dist_coeffs`/`D`), and the pose R (3x3), t (3x1) with p_world = R p_cam + t.
struct OpenCvXmlCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Distortion distortion;
  Transform3d T_world_cam;
  bool has_pose = false;
};
Expected<OpenCvXmlCamera> ParseOpenCvCameraXml(std::string_view text, std::string_view source_name);

// Pinhole intrinsics of an organized cloud, by least squares on u = fx x/z + cx and v = fy y/z + cy
// over its finite points (each point's pixel is its position in the grid). Also returns the RMS
// residual in pixels.
struct IntrinsicsFit {
  PinholeIntrinsics intrinsics;
  double rms_px = 0;
  std::size_t points = 0;
};
Expected<IntrinsicsFit> FitOrganizedIntrinsics(const std::vector<Eigen::Vector3f>& positions,
                                               int width, int height);

}  // namespace telemesh::io
