#include "telemesh/pipeline/capture.hpp"
#include "telemesh/pipeline/internal/capture_access.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

namespace telemesh::pipeline {
namespace {

// Two cameras 2.1 m in front of and behind a sphere at the origin, looking at it (a front/back rig,
// seed 001).
Rig FrontBack(bool distorted) {
  Rig rig;
  for (int i = 0; i < 2; ++i) {
    SensorCalibration s;
    s.name = i == 0 ? "front" : "back";
    s.depth_camera.intrinsics = PinholeIntrinsics::FromFov(512, 424, 70.6, 60.0);
    if (distorted) s.depth_camera.distortion = {0.09, -0.27, 0, 0, 0.095, 0, 0, 0};
    s.color_camera = s.depth_camera;
    // Camera z axis towards the origin; the back camera turned half round about y.
    s.T_rig_depth = Transform3d::FromAxisAngle({0, 1, 0}, i == 0 ? 0.0 : M_PI, {0, 0, 0}) *
                    Transform3d::FromRt(Eigen::Matrix3d::Identity(), {0, 0, -2.1});
    rig.sensors.push_back(s);
  }
  return rig;
}

// Depth of the sphere (radius r at the rig origin) through the camera model, with its foreground
// mask.
RGBDFrame Render(const Rig& rig, std::uint32_t id, double r) {
  const SensorCalibration& s = rig.sensors[id];
  const CameraModel& cam = s.depth_camera;
  const Transform3d T_cam_rig = s.T_rig_depth.Inverse();
  const Eigen::Vector3d c = T_cam_rig * Eigen::Vector3d::Zero();
  RGBDFrame f;
  f.sensor_id = id;
  f.depth.raw = Image<std::uint16_t>(cam.intrinsics.width, cam.intrinsics.height, 0);
  f.mask = MaskImage(cam.intrinsics.width, cam.intrinsics.height, 0);
  for (int v = 0; v < cam.intrinsics.height; ++v)
    for (int u = 0; u < cam.intrinsics.width; ++u) {
      const Eigen::Vector3d ray = cam.Unproject({u, v}, 1.0);  // z = 1
      const double a = ray.squaredNorm(), b = -2 * ray.dot(c), cc = c.squaredNorm() - r * r;
      const double disc = b * b - 4 * a * cc;
      if (disc < 0) continue;
      f.depth.raw(u, v) =
          static_cast<std::uint16_t>(std::lround((-b - std::sqrt(disc)) / (2 * a) * 1000));
      f.mask(u, v) = 255;
    }
  return f;
}

TEST(Capture, FrontAndBackCamerasCloseTheSurface) {
  for (bool distorted : {false, true}) {
    const Rig rig = FrontBack(distorted);
    FrameSet set;
    set.frames = {Render(rig, 0, 0.3), Render(rig, 1, 0.3)};
    CaptureConfig cfg;
    cfg.voxel_m = 0.01f;
    CapturePipeline pipeline(rig, cfg);
    const Parallel pool(2);
    for (int repeat = 0; repeat < 2; ++repeat) {  // the second frame reuses the volume's memory
      const CaptureResult r = pipeline.Process(set, pool);
      EXPECT_EQ(r.cameras_used, 2u);
      ASSERT_GT(r.mesh.num_triangles(), 1000u);
      double sum = 0;
      int front = 0, back = 0;
      for (const auto& p : r.mesh.positions) {
        sum += std::abs(p.norm() - 0.3);
        front += p.z() < -0.1f;
        back += p.z() > 0.1f;
      }
      // On the sphere (through the lens model when distorted), and both halves present.
      EXPECT_LT(sum / static_cast<double>(r.mesh.num_vertices()), 0.002)
          << "distorted " << distorted;
      EXPECT_GT(front, 500);
      EXPECT_GT(back, 500);
      EXPECT_GT(r.times.total_ms(), 0.0);
    }
  }
}

TEST(Capture, AMissingCameraFusesTheOthers) {
  const Rig rig = FrontBack(false);
  FrameSet set;
  set.frames = {Render(rig, 1, 0.3)};
  CapturePipeline pipeline(rig, {});
  const CaptureResult r = pipeline.Process(set, Parallel(2));
  EXPECT_EQ(r.cameras_used, 1u);
  int front = 0;
  for (const auto& p : r.mesh.positions) front += p.z() < -0.1f;
  EXPECT_EQ(front, 0);
  EXPECT_GT(r.mesh.num_triangles(), 500u);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(r.warnings[0], "camera front: no frame in this set; meshing without it");
}

TEST(Capture, OutOfSyncCamerasAndEmptyMasksAreReportedAndTheRestIsMeshed) {
  const Rig rig = FrontBack(false);
  FrameSet set;
  set.t_ns = 1'000'000'000;
  set.frames = {Render(rig, 0, 0.3), Render(rig, 1, 0.3)};
  set.frames[0].t_capture_ns = set.t_ns + 5'000'000;   // 5 ms: within the tolerance
  set.frames[1].t_capture_ns = set.t_ns + 45'000'000;  // 45 ms: beyond it, still used
  CapturePipeline pipeline(rig, {});
  CaptureResult r = pipeline.Process(set, Parallel(2));
  EXPECT_EQ(r.cameras_used, 2u);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(r.warnings[0],
            "camera back: captured 45.0 ms from the frame set's time (tolerance 20.0 ms)");
  set.frames[1].t_capture_ns = set.t_ns;
  set.frames[0].mask.Fill(0);  // the person left camera front's view
  r = pipeline.Process(set, Parallel(2));
  EXPECT_EQ(r.cameras_used, 1u);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(r.warnings[0],
            "camera front: the mask keeps no valid depth in this frame; it is left out");
  EXPECT_GT(r.mesh.num_triangles(), 500u);
  // A mask of another size than its depth is named and ignored, for every method.
  set.frames[0].mask = MaskImage(10, 12, 1);
  for (SurfaceMethod method : {SurfaceMethod::kTsdf, SurfaceMethod::kOccupancy,
                               SurfaceMethod::kHoppe, SurfaceMethod::kOrganized}) {
    CaptureConfig config;
    config.method = method;
    CapturePipeline other(rig, config);
    r = other.Process(set, Parallel(2));
    ASSERT_FALSE(r.warnings.empty());
    EXPECT_NE(r.warnings[0].find("camera front: mask is 10x12 but depth is"), std::string::npos)
        << r.warnings[0];
    EXPECT_EQ(r.cameras_used, 2u);
    EXPECT_GT(r.mesh.num_triangles(), 500u);
  }
}

// The accurately named stage timers say the same time as the older names they sit beside:
// depth_cleanup_ms is undistort_ms; for organized, triangulate_ms is fuse_ms and stitch_ms is
// mesh_ms; the volume methods leave the organized ones at 0.
TEST(Capture, NamedStageTimersMatchTheOlderNames) {
  const Rig rig = FrontBack(false);
  FrameSet set;
  set.frames = {Render(rig, 0, 0.3), Render(rig, 1, 0.3)};
  for (SurfaceMethod method : {SurfaceMethod::kTsdf, SurfaceMethod::kOrganized}) {
    CaptureConfig config;
    config.method = method;
    CapturePipeline pipeline(rig, config);
    const CaptureResult r = pipeline.Process(set, Parallel(2));
    const StageTimes& t = r.times;
    EXPECT_GT(t.depth_cleanup_ms, 0.0);
    EXPECT_EQ(t.depth_cleanup_ms, t.undistort_ms);
    if (method == SurfaceMethod::kOrganized) {
      EXPECT_GT(t.triangulate_ms, 0.0);
      EXPECT_GT(t.stitch_ms, 0.0);
      EXPECT_NEAR(t.triangulate_ms, t.fuse_ms, 1e-3);  // fuse_ms adds an empty volume step
      EXPECT_EQ(t.stitch_ms, t.mesh_ms);
    } else {
      EXPECT_EQ(t.triangulate_ms, 0.0);
      EXPECT_EQ(t.stitch_ms, 0.0);
    }
  }
}

// LastInput (what benchmarks hand to peers) is the undistorted, masked depth the methods fused: in
// the ideal intrinsics it back-projects onto the sphere, and it keeps nearly every masked pixel.
TEST(Capture, LastInputIsTheUndistortedDepthTheMethodsFused) {
  const Rig rig = FrontBack(true);
  FrameSet set;
  set.frames = {Render(rig, 0, 0.3), Render(rig, 1, 0.3)};
  CapturePipeline pipeline(rig, CaptureConfig{});
  const Parallel pool(2);
  (void)pipeline.Process(set, pool);
  for (std::uint32_t i = 0; i < 2; ++i) {
    const auto in = internal::LastInput(pipeline, i);
    ASSERT_EQ(in.depth.width(), in.intrinsics.width);
    ASSERT_EQ(in.mask.size(), in.depth.raw.size());
    std::size_t raw_valid = 0;
    for (std::uint16_t d : set.frames[i].depth.raw.pixels()) raw_valid += d != 0;
    std::vector<double> off;  // distance of each back-projected pixel from the sphere
    const Transform3d& T = rig.sensors[i].T_rig_depth;
    for (int y = 0; y < in.depth.height(); ++y) {
      for (int x = 0; x < in.depth.width(); ++x) {
        if (in.depth.raw(x, y) == 0 || in.mask(x, y) == 0) continue;
        const double z = in.depth.MetresAt(x, y);
        const Eigen::Vector3d p((x - in.intrinsics.cx) * z / in.intrinsics.fx,
                                (y - in.intrinsics.cy) * z / in.intrinsics.fy, z);
        off.push_back(std::abs((T * p).norm() - 0.3));
      }
    }
    EXPECT_GT(static_cast<double>(off.size()), 0.9 * static_cast<double>(raw_valid));
    EXPECT_LT(static_cast<double>(off.size()), 1.1 * static_cast<double>(raw_valid));
    std::sort(off.begin(), off.end());
    ASSERT_FALSE(off.empty());
    EXPECT_LT(off[off.size() * 9 / 10], 0.003) << "camera " << i;
  }
}

// Cleaning only the foreground's box (the default for occupancy, hoppe and organized when masks or
// z_max select the person) gives the same mesh as cleaning the whole image, bit for bit, and so
// do 1 and 2 threads. The sphere stands before a 3.5 m wall, so the silhouette has flying-pixel
// edges and the wall outside the box is what the box leaves out.
TEST(Capture, ForegroundBoxCleanupGivesTheMeshOfTheWholeImage) {
  const Rig rig = FrontBack(false);
  FrameSet set;
  set.frames = {Render(rig, 0, 0.3), Render(rig, 1, 0.3)};
  for (RGBDFrame& f : set.frames) {
    for (std::uint16_t& d : f.depth.raw.pixels()) d = d == 0 ? 3500 : d;
  }
  for (const SurfaceMethod method :
       {SurfaceMethod::kOccupancy, SurfaceMethod::kHoppe, SurfaceMethod::kOrganized}) {
    for (const bool z_max : {false, true}) {
      TriangleMesh meshes[3];
      std::size_t nonzero[3] = {0, 0, 0};
      int run = 0;
      for (const auto& [box, threads] :
           {std::pair{false, 2}, std::pair{true, 2}, std::pair{true, 1}}) {
        CaptureConfig cfg;
        cfg.method = method;
        cfg.depth.foreground_box = box;
        cfg.segmentation.use_masks = !z_max;  // z_max alone selects the sphere (seed 002)
        cfg.segmentation.z_max_m = z_max ? 3.0f : 0.0f;
        CapturePipeline pipeline(rig, cfg);
        CaptureResult r = pipeline.Process(set, Parallel(threads));
        ASSERT_TRUE(r.warnings.empty()) << r.warnings.front();
        for (std::uint16_t d : internal::LastInput(pipeline, 0).depth.raw.pixels())
          nonzero[run] += d != 0;
        meshes[run++] = std::move(r.mesh);
      }
      const std::string what =
          fmt::format("{}, {}", SurfaceMethodName(method), z_max ? "z_max" : "masks");
      ASSERT_GT(meshes[0].num_triangles(), 1000u) << what;
      for (int i = 1; i < 3; ++i) {
        EXPECT_EQ(meshes[i].positions, meshes[0].positions) << what << ", run " << i;
        EXPECT_EQ(meshes[i].triangles, meshes[0].triangles) << what << ", run " << i;
      }
      // The box path ran: the wall outside the sphere's box is no longer in the cleaned depth.
      EXPECT_LT(nonzero[1], nonzero[0] / 2) << what;
    }
  }
}

}  // namespace
}  // namespace telemesh::pipeline
