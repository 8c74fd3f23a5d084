#include "telemesh/tracking/model_view.hpp"

#include <cassert>
#include <limits>

#include "telemesh/preprocess/points.hpp"

namespace telemesh::tracking {

void ModelViewFromFrame(ImageView<const float> depth_m, ImageView<const Rgb8> color,
                        const PinholeIntrinsics& K, const Transform3d& T_world_ref,
                        const Parallel& pool, ModelView& out) {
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
  const auto point_at = [&](int x, int y, Eigen::Vector3f& p) {
    const float z = depth_m(x, y);
    if (!(z > 0)) return false;
    p = cam.Unproject(static_cast<float>(x), static_cast<float>(y), z);
    return true;
  };
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      Eigen::Vector3f* pts = out.points.Row(y).data();
      Eigen::Vector3f* nrm = out.normals.Row(y).data();
      for (int x = 0; x < w; ++x) {
        Eigen::Vector3f n;
        if (preprocess::GridNormal(point_at, x, y, w, h, rule, n)) {
          point_at(x, y, pts[x]);
          nrm[x] = n;
        } else {
          pts[x] = none;
          nrm[x] = none;
        }
      }
      if (with_color) {
        float* in = out.intensity.Row(y).data();
        const Rgb8* c = color.Row(y).data();
        for (int x = 0; x < w; ++x) in[x] = Intensity(c[x]);
      }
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
