// The one triangle rasterizer: edge functions over pixel centres with a z-test on 1/z into a
// visibility buffer (per pixel the nearest triangle's id), near-plane clipping, and a serial
// pinhole driver. The simulator's renderer (sim/render.hpp: banded, parallel, with an exact ray
// resolve) and texture previews (texture/render.hpp) are built on it; each resolves the ids into
// its own outputs.
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"

namespace telemesh {

// The id of a pixel no triangle covers.
inline constexpr std::uint32_t kNoTriangle = std::numeric_limits<std::uint32_t>::max();

// A vertex on the raster grid: pixel position (pixel centres at integers) and 1/z, which is
// affine in screen space and so interpolates linearly with screen barycentrics.
struct ScreenVertex {
  double u, v, iz;
};

// Rows of a visibility buffer (row-major, `width` pixels a row, caller-owned): 1/z of the nearest
// surface (0 = nothing) and its triangle id (kNoTriangle = nothing).
struct VisibilityTarget {
  int width = 0, height = 0;
  float* inv_z = nullptr;
  std::uint32_t* ids = nullptr;
};

// Draws triangle abc as `id` into rows [row0, row1) of `target` (0 <= row0, row1 <= height):
// every pixel whose centre it covers, within a barycentric tolerance of 1e-7 so that neighbours
// leave no cracks, and where its 1/z is larger than the buffer's (nearer), takes its id and 1/z.
// Ties keep what was drawn first. Both orientations are drawn (cull before); triangles of zero
// screen area draw nothing. Precondition: every iz > 0 (clip at a near plane first).
// Thread-safety: calls on disjoint rows may run concurrently.
void RasterTriangle(const ScreenVertex& a, const ScreenVertex& b, const ScreenVertex& c,
                    std::uint32_t id, int row0, int row1, const VisibilityTarget& target);

// Sutherland–Hodgman clipping of triangle `in` (camera coordinates) to the half space
// z >= near_z: writes the corners of the part in front, in order, to `out` and returns their
// count (0, 3 or 4; draw it as the fan out[0], out[i], out[i + 1]).
int ClipNear(const Eigen::Vector3f (&in)[3], float near_z, Eigen::Vector3f (&out)[4]);

// An owning visibility buffer, for serial renderers.
struct VisibilityBuffer {
  int width = 0, height = 0;
  std::vector<float> inv_z;
  std::vector<std::uint32_t> ids;

  // Resizes to w x h (reusing the memory) and empties every pixel.
  void Reset(int w, int h);
  VisibilityTarget target() { return {width, height, inv_z.data(), ids.data()}; }
  std::uint32_t id(int x, int y) const {
    return ids[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
               static_cast<std::size_t>(x)];
  }
};

// Serial: draws every triangle (both faces) of the mesh with vertices `positions_cam` (camera
// coordinates) seen by the pinhole `k` (no distortion), clipped at z = near_z, into `out` (reset
// to k's size first). Ids are indices into `triangles`.
void RasterizePinhole(std::span<const Eigen::Vector3f> positions_cam,
                      std::span<const Triangle> triangles, const PinholeIntrinsics& k, float near_z,
                      VisibilityBuffer& out);

}  // namespace telemesh
