// Background removal and people segmentation on depth images, selectable and combinable:
//   - the z_max threshold of seed 002 (keep what is nearer than z_max),
//   - a learned per-pixel background model (depth statistics of an empty scene: foreground where a
//     pixel is nearer than the background by more than k sigma),
//   - floor plane removal (RANSAC on the back-projected depth),
//   - depth-connected components that keep the people and give a body-index image like the Kinect
//     SDK's (0-5 person id by decreasing size, kBodyIndexNone = background).
// Masks are MaskImage (0 background, 1 foreground) until the last step labels them.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"

namespace telemesh::preprocess {

// mask = 1 where depth is valid and nearer than z_max_m (seed 002's user extraction), else 0.
// Returns the foreground pixel count.
std::int64_t ThresholdMask(const DepthImage& depth, float z_max_m, MaskImage& mask);

// Per-pixel background depth statistics (Welford running mean and variance per pixel), learned
// from frames of the empty scene or the first N frames of a capture.
class BackgroundModel {
 public:
  struct Config {
    float k_sigma = 4.0f;             // foreground when nearer than mean - k sigma - min_margin_m
    float min_margin_m = 0.03f;       // never closer than this to the background (quantization)
    float min_valid_fraction = 0.5f;  // a pixel valid in fewer learning frames has no background
  };

  BackgroundModel() = default;
  explicit BackgroundModel(const Config& config) : config_(config) {}

  // Adds one frame of the empty scene. The first frame fixes the size; later frames of another
  // size are refused with an error giving both.
  Status Learn(const DepthImage& depth);
  int frames() const { return frames_; }
  // ANDs `mask` (or sets it when empty) with "foreground against the background": nearer than the
  // background by the margin, or valid where the background never was. Returns foreground pixels.
  Expected<std::int64_t> Apply(const DepthImage& depth, MaskImage& mask) const;
  // Background mean and standard deviation at a pixel in metres (0, 0 where unknown), for tests.
  std::pair<float, float> At(int x, int y) const;

 private:
  Config config_;
  int width_ = 0, height_ = 0, frames_ = 0;
  float units_per_m_ = 1000.0f;
  std::vector<float> mean_, m2_;  // raw units
  std::vector<std::uint16_t> count_;
};

struct Plane {
  Eigen::Vector3f normal = Eigen::Vector3f::UnitY();  // unit; points towards the camera side
  float d = 0;                                        // n . x + d = 0
  float Distance(const Eigen::Vector3f& p) const { return normal.dot(p) + d; }
};

struct FloorConfig {
  float inlier_m = 0.02f;  // points within this of the plane are floor
  int iterations = 200;
  int sample_stride = 4;  // RANSAC fits on every n-th pixel per axis
  // When set (unit, camera frame), only planes whose normal is within max_tilt_deg of it count —
  // the floor, not a wall or a table top that happens to be larger.
  std::optional<Eigen::Vector3f> up_in_camera;
  float max_tilt_deg = 15.0f;
  std::uint64_t seed = 1;  // RANSAC is deterministic for a seed
};

// RANSAC plane fit on the back-projected pixels (undistorted depth, pinhole intrinsics) that the
// mask keeps (all valid pixels when the mask is empty), refined by least squares on its inliers.
// kNotFound when no plane has enough support (1 % of the sampled points).
Expected<Plane> FitFloorPlane(const DepthImage& depth, const PinholeIntrinsics& intrinsics,
                              const MaskImage& mask, const FloorConfig& config);
// Sets mask to 0 where the pixel's point is within `inlier_m` of the plane, or below it (the far
// side from the camera). Returns the pixels removed.
std::int64_t RemovePlane(const DepthImage& depth, const PinholeIntrinsics& intrinsics,
                         const Plane& plane, float inlier_m, MaskImage& mask);

struct ComponentConfig {
  float max_step_m = 0.05f;  // 4-neighbours farther apart than this (scaled by depth) are cut
  int min_pixels = 500;      // smaller components are noise, not people
  int max_people = 6;        // the Kinect body index has six ids
};

// Reusable buffers for LabelPeople.
struct ComponentScratch {
  std::vector<std::int32_t> label;
  std::vector<std::int32_t> stack;
  std::vector<std::int64_t> sizes;
};

// Depth-connected components of the mask's foreground; the max_people largest of at least
// min_pixels get ids 0, 1, ... by decreasing size, every other pixel kBodyIndexNone. Returns the
// number of people.
int LabelPeople(const DepthImage& depth, const MaskImage& mask, const ComponentConfig& config,
                BodyIndexImage& body_index, ComponentScratch& scratch);

// body index -> mask (id + 1, 0 background), the convention frames carry (core/frame.hpp).
void BodyIndexToMask(const BodyIndexImage& body_index, MaskImage& mask);

}  // namespace telemesh::preprocess
