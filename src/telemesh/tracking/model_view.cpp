#include "telemesh/tracking/model_view.hpp"

#include <algorithm>
#include <cassert>
#include <limits>

#include "telemesh/preprocess/points.hpp"

namespace telemesh::tracking {

void ModelViewFromFrame(ImageView<const float> depth_m, ImageView<const Rgb8> color,
                        const PinholeIntrinsics& K, const Transform3d& T_world_ref,
                        const Parallel& pool, ModelView& out, int normal_radius_px) {
  assert(depth_m.width() == K.width && depth_m.height() == K.height);
  const int w = depth_m.width(), h = depth_m.height();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const Eigen::Vector3f none(nan, nan, nan);
  out.T_world_ref = T_world_ref;
  out.intrinsics = K;
  out.points.Resize(w, h);
  out.normals.Resize(w, h);
  const bool with_color = color.width() == w && color.height() == h;
  if (with_color)
    out.intensity.Resize(w, h);
  else
    out.intensity = {};
  const PinholeF cam = PinholeF::From(K);
  const preprocess::GridNormalRule rule{};
  const int r = std::max(1, normal_radius_px);
  // Points first, then normals from the point image, then no point where there is no normal.
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      const float* z = depth_m.Row(y).data();
      Eigen::Vector3f* pts = out.points.Row(y).data();
      for (int x = 0; x < w; ++x)
        pts[x] =
            z[x] > 0 ? cam.Unproject(static_cast<float>(x), static_cast<float>(y), z[x]) : none;
      if (with_color) {
        float* in = out.intensity.Row(y).data();
        const Rgb8* c = color.Row(y).data();
        for (int x = 0; x < w; ++x) in[x] = Intensity(c[x]);
      }
    }
  });
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      Eigen::Vector3f* nrm = out.normals.Row(y).data();
      for (int x = 0; x < w; ++x) {
        // Neighbours normal_radius_px apart: a longer baseline than the adjacent pixels averages
        // out the depth noise (Kinect's disparity steps) that would tilt the planes.
        const auto spread = [&](int xq, int yq, Eigen::Vector3f& p) {
          const int xs = x + r * (xq - x), ys = y + r * (yq - y);
          if (xs < 0 || ys < 0 || xs >= w || ys >= h) return false;
          p = out.points(xs, ys);
          return p.z() > 0;
        };
        Eigen::Vector3f n;
        nrm[x] = preprocess::GridNormal(spread, x, y, w, h, rule, n) ? n : none;
      }
    }
  });
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      Eigen::Vector3f* pts = out.points.Row(y).data();
      const Eigen::Vector3f* nrm = out.normals.Row(y).data();
      for (int x = 0; x < w; ++x)
        if (!(nrm[x].z() == nrm[x].z())) pts[x] = none;
    }
  });
}

ModelView ModelViewFromFrame(const DepthImageM& depth_m, const ColorImage& color,
                             const PinholeIntrinsics& K, const Transform3d& T_world_ref) {
  ModelView out;
  const Parallel serial(1);
  ModelViewFromFrame(depth_m.view(), color.view(), K, T_world_ref, serial, out);
  return out;
}

}  // namespace telemesh::tracking
