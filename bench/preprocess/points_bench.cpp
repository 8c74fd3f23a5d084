// Point extraction of one Kinect v2 frame (512 x 424 depth, distorted, 1920 x 1080 colour camera
// 52 mm to the side): back-projection alone, with normals, with colour registration, and with the
// colour z-buffer. Buffers are reused across iterations, as the pipeline reuses them per frame.
#include <cmath>

#include <benchmark/benchmark.h>

#include "telemesh/preprocess/points.hpp"

namespace telemesh::preprocess {
namespace {

struct Frame {
  SensorCalibration sensor;
  RGBDFrame frame;
};

// A room-like depth image: a slanted back wall with a ball in front, the colour image a gradient.
const Frame& KinectFrame() {
  static const Frame f = [] {
    Frame r;
    r.sensor.depth_camera.intrinsics = PinholeIntrinsics::FromFov(512, 424, 70.6, 60.0);
    r.sensor.depth_camera.distortion.k1 = 0.09;
    r.sensor.depth_camera.distortion.k2 = -0.26;
    r.sensor.depth_camera.distortion.k3 = 0.08;
    r.sensor.color_camera.intrinsics = PinholeIntrinsics::FromFov(1920, 1080, 84.1, 53.8);
    r.sensor.T_color_depth =
        Transform3d::FromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.052, 0, 0));
    r.frame.depth = {Image<std::uint16_t>(512, 424), 1000.0f};
    for (int y = 0; y < 424; ++y)
      for (int x = 0; x < 512; ++x) {
        const double dx = x - 256.0, dy = y - 212.0;
        const double wall = 3000 + 2 * dx;
        const double ball =
            dx * dx + dy * dy < 80 * 80 ? 1500 - std::sqrt(80 * 80 - dx * dx - dy * dy) : 1e9;
        r.frame.depth.raw(x, y) = static_cast<std::uint16_t>(std::min(wall, ball));
      }
    r.frame.color = ColorImage(1920, 1080);
    for (int y = 0; y < 1080; ++y)
      for (int x = 0; x < 1920; ++x)
        r.frame.color(x, y) = {static_cast<std::uint8_t>(x & 255),
                               static_cast<std::uint8_t>(y & 255), 128};
    return r;
  }();
  return f;
}

void Run(benchmark::State& state, bool normals, bool colors, bool occlusion) {
  const Frame& f = KinectFrame();
  const Parallel pool(static_cast<int>(state.range(0)));
  PointExtractor ex(f.sensor);
  PointExtractionConfig cfg;
  cfg.normals = normals;
  cfg.colors = colors;
  cfg.occlusion_test = occlusion;
  PointCloud cloud;
  ex.Extract(f.frame, Transform3f::Identity(), cfg, pool, cloud);  // first touch outside the loop
  for (auto _ : state) {
    ex.Extract(f.frame, Transform3f::Identity(), cfg, pool, cloud);
    benchmark::DoNotOptimize(cloud.positions.data());
  }
  state.counters["points"] = static_cast<double>(cloud.size());
  state.counters["threads"] = static_cast<double>(state.range(0));
}

void BM_BackProject(benchmark::State& s) { Run(s, false, false, false); }
void BM_BackProjectNormals(benchmark::State& s) { Run(s, true, false, false); }
void BM_BackProjectNormalsColour(benchmark::State& s) { Run(s, true, true, false); }
void BM_BackProjectNormalsColourOcclusion(benchmark::State& s) { Run(s, true, true, true); }

BENCHMARK(BM_BackProject)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BackProjectNormals)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BackProjectNormalsColour)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BackProjectNormalsColourOcclusion)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace telemesh::preprocess
