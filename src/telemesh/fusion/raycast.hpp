// Raycasting a TSDF map from a camera pose (KinectFusion, Newcombe et al. 2011, section 3.4): the
// surface a tracker aligns the next frame to. Each pixel's ray marches the trilinear tsdf in steps
// of the distance it reads (at least a voxel; whole blocks where the map has none) until the tsdf
// turns from positive to negative, then places the hit at the interpolated zero crossing.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"
#include "telemesh/fusion/tsdf_volume.hpp"

namespace telemesh::fusion {

struct RaycastConfig {
  float min_depth_m = 0.1f;  // rays start at this depth (along the optical axis)
  float max_depth_m = 5.0f;  // and end here
  float min_weight = 0.0f;   // a voxel counts as observed with weight > min_weight
};

// Camera-frame images, one pixel per pixel of the intrinsics; NaN points and normals (and black
// colour) where the ray meets no surface, NaN normals too where no neighbouring ray hits the same
// surface on one of the axes (normals come from the neighbouring hits).
struct RaycastImages {
  Image<Eigen::Vector3f> points;   // the hit in the camera frame (metres)
  Image<Eigen::Vector3f> normals;  // unit surface normal in the camera frame, facing the camera
  Image<Rgb8> color;               // the nearest voxel's colour; empty if the map has none
  // Reused between calls: the depth range the map's blocks cover per 8x8 pixel tile, and each
  // block's tile rectangle and depth range.
  struct TileRange {
    float z_min, z_max;
  };
  struct BlockRect {
    std::int16_t u0, u1, v0, v1;  // tiles, inclusive; u0 > u1 when out of view
    float z_min, z_max;
  };
  std::vector<TileRange> tiles;
  std::vector<BlockRect> rects;
};

// Casts every pixel's ray of a pinhole camera at T_world_cam into `volume`, rows in parallel on
// `pool`; `out` is resized to the image (buffers are reused between calls). Rays march only
// through the depth range the map's blocks cover in their 8x8 pixel tile (InfiniTAM's range
// image: every block's box projected into the tiles first), so empty space costs nothing.
void Raycast(const TsdfVolume& volume, const PinholeIntrinsics& intrinsics,
             const Transform3d& T_world_cam, const Parallel& pool, RaycastImages& out,
             const RaycastConfig& config = {});

}  // namespace telemesh::fusion
