#include "telemesh/sim/preview.hpp"

#include <algorithm>
#include <cmath>

namespace telemesh::sim {
namespace {

// Google's Turbo colour map (Mikhailov 2019), polynomial approximation, t in [0, 1].
Rgb8 Turbo(float t) {
  t = std::clamp(t, 0.0f, 1.0f);
  const float r =
      0.13572138f +
      t * (4.61539260f +
           t * (-42.66032258f + t * (132.13108234f + t * (-152.94239396f + t * 59.28637943f))));
  const float g =
      0.09140261f +
      t * (2.19418839f +
           t * (4.84296658f + t * (-14.18503333f + t * (4.27729857f + t * 2.82956604f))));
  const float b =
      0.10667330f +
      t * (12.64194608f +
           t * (-60.58204836f + t * (110.36276771f + t * (-89.90310912f + t * 27.34824973f))));
  const auto q = [](float v) {
    return static_cast<std::uint8_t>(std::clamp(v * 255.0f + 0.5f, 0.0f, 255.0f));
  };
  return {q(r), q(g), q(b)};
}

}  // namespace

void ContactSheet(const FrameSet& set, const Rig& rig, ColorImage& out) {
  int width = 0, height = 0;
  for (const RGBDFrame& f : set.frames) {
    const int h = f.depth.height();
    const int cw =
        f.color.empty()
            ? 0
            : static_cast<int>(std::lround(double(f.color.width()) * h / f.color.height()));
    width = std::max(width, f.depth.width() + cw);
    height += h;
  }
  out = ColorImage(width, height, Rgb8{24, 24, 24});
  int y0 = 0;
  for (const RGBDFrame& f : set.frames) {
    const SensorCalibration& cal = rig.sensors[f.sensor_id];
    const double zmin = cal.min_depth_m > 0 ? cal.min_depth_m : 0.3;
    const double zmax = cal.max_depth_m > zmin ? cal.max_depth_m : 5.0;
    const int dw = f.depth.width(), dh = f.depth.height();
    for (int y = 0; y < dh; ++y) {
      for (int x = 0; x < dw; ++x) {
        const float z = f.depth.MetresAt(x, y);
        out(x, y0 + y) =
            z > 0 ? Turbo(1.0f - static_cast<float>((z - zmin) / (zmax - zmin))) : Rgb8{0, 0, 0};
      }
    }
    if (!f.color.empty()) {
      const int cw = static_cast<int>(std::lround(double(f.color.width()) * dh / f.color.height()));
      const double s = double(f.color.height()) / dh;
      for (int y = 0; y < dh; ++y) {
        const int sy = std::min(f.color.height() - 1, static_cast<int>((y + 0.5) * s));
        for (int x = 0; x < cw && dw + x < width; ++x) {
          const int sx = std::min(f.color.width() - 1, static_cast<int>((x + 0.5) * s));
          out(dw + x, y0 + y) = f.color(sx, sy);
        }
      }
    }
    y0 += dh;
  }
}

}  // namespace telemesh::sim
