#include "telemesh/core/raster.hpp"

#include <algorithm>
#include <cmath>

namespace telemesh {

// Edge-function rasterization (Pineda 1988). Pixel centres at integers; a small tolerance on the
// barycentrics closes cracks between neighbours (shared pixels are drawn twice and the z-test
// keeps the nearer, the earlier triangle on exact ties). Double precision: the edge functions of
// long thin triangles far from the origin lose too much in float.
void RasterTriangle(const ScreenVertex& a, const ScreenVertex& b, const ScreenVertex& c,
                    std::uint32_t id, int row0, int row1, const VisibilityTarget& g) {
  const double area = (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
  if (std::abs(area) < 1e-12) return;
  const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({a.u, b.u, c.u}))));
  const int x1 = std::min(g.width - 1, static_cast<int>(std::floor(std::max({a.u, b.u, c.u}))));
  const int y0 = std::max(row0, static_cast<int>(std::ceil(std::min({a.v, b.v, c.v}))));
  const int y1 = std::min(row1 - 1, static_cast<int>(std::floor(std::max({a.v, b.v, c.v}))));
  if (x0 > x1 || y0 > y1) return;
  const double inv = 1.0 / area;
  // Normalized barycentric of vertex a is the edge function of (b, c), and so on:
  // bk = A*x + B*y + C.
  const double A0 = -(c.v - b.v) * inv, B0 = (c.u - b.u) * inv, C0 = -(A0 * b.u + B0 * b.v);
  const double A1 = -(a.v - c.v) * inv, B1 = (a.u - c.u) * inv, C1 = -(A1 * c.u + B1 * c.v);
  const double A2 = -(b.v - a.v) * inv, B2 = (b.u - a.u) * inv, C2 = -(A2 * a.u + B2 * a.v);
  constexpr double kTol = -1e-7;
  for (int y = y0; y <= y1; ++y) {
    // The span of this row where all three barycentrics are >= kTol (solved per edge), widened by
    // a pixel on each side; the per-pixel test below stays the arbiter, so the span only saves
    // work on large triangles.
    double lo = x0, hi = x1;
    const double A[3] = {A0, A1, A2}, R[3] = {B0 * y + C0, B1 * y + C1, B2 * y + C2};
    for (int k = 0; k < 3 && x1 - x0 > 16; ++k) {
      if (A[k] > 1e-12) {
        lo = std::max(lo, (kTol - R[k]) / A[k] - 1.0);
      } else if (A[k] < -1e-12) {
        hi = std::min(hi, (kTol - R[k]) / A[k] + 1.0);
      }
    }
    if (lo > hi) continue;
    const int xs = std::max(x0, static_cast<int>(std::ceil(lo)));
    const int xe = std::min(x1, static_cast<int>(std::floor(hi)));
    double w0 = A0 * xs + B0 * y + C0, w1 = A1 * xs + B1 * y + C1, w2 = A2 * xs + B2 * y + C2;
    float* zrow = g.inv_z + static_cast<std::ptrdiff_t>(y) * g.width;
    std::uint32_t* irow = g.ids + static_cast<std::ptrdiff_t>(y) * g.width;
    for (int x = xs; x <= xe; ++x, w0 += A0, w1 += A1, w2 += A2) {
      if (w0 < kTol || w1 < kTol || w2 < kTol) continue;
      const auto iz = static_cast<float>(w0 * a.iz + w1 * b.iz + w2 * c.iz);
      if (iz > zrow[x]) {
        zrow[x] = iz;
        irow[x] = id;
      }
    }
  }
}

int ClipNear(const Eigen::Vector3f (&in)[3], float near_z, Eigen::Vector3f (&out)[4]) {
  // Sutherland & Hodgman 1974, one plane: keep the corners in front, add the edge crossings.
  int n = 0;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3f &p = in[i], &q = in[(i + 1) % 3];
    const bool pin = p.z() >= near_z, qin = q.z() >= near_z;
    if (pin) out[n++] = p;
    if (pin != qin) out[n++] = p + (q - p) * ((near_z - p.z()) / (q.z() - p.z()));
  }
  return n;
}

void VisibilityBuffer::Reset(int w, int h) {
  width = w;
  height = h;
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  inv_z.assign(n, 0.0f);
  ids.assign(n, kNoTriangle);
}

void RasterizePinhole(std::span<const Eigen::Vector3f> positions_cam,
                      std::span<const Triangle> triangles, const PinholeIntrinsics& k, float near_z,
                      VisibilityBuffer& out) {
  out.Reset(k.width, k.height);
  const VisibilityTarget target = out.target();
  const auto project = [&](const Eigen::Vector3f& p) {
    const double iz = 1.0 / static_cast<double>(p.z());
    return ScreenVertex{k.fx * p.x() * iz + k.cx, k.fy * p.y() * iz + k.cy, iz};
  };
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const Triangle& tri = triangles[t];
    const Eigen::Vector3f in[3] = {positions_cam[tri[0]], positions_cam[tri[1]],
                                   positions_cam[tri[2]]};
    const auto id = static_cast<std::uint32_t>(t);
    if (in[0].z() >= near_z && in[1].z() >= near_z && in[2].z() >= near_z) {
      RasterTriangle(project(in[0]), project(in[1]), project(in[2]), id, 0, k.height, target);
      continue;
    }
    Eigen::Vector3f poly[4];
    const int n = ClipNear(in, near_z, poly);
    ScreenVertex s[4];
    for (int i = 0; i < n; ++i) s[i] = project(poly[i]);
    for (int i = 1; i + 1 < n; ++i) RasterTriangle(s[0], s[i], s[i + 1], id, 0, k.height, target);
  }
}

}  // namespace telemesh
