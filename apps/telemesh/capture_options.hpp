// The capture pipeline's command-line options, shared by `demo`, `reconstruct` and the benchmarks:
// one place maps flags to pipeline::CaptureConfig, so every command names them the same way.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

#include "telemesh/core/expected.hpp"
#include "telemesh/pipeline/capture.hpp"

namespace telemesh::app {

struct CaptureOptions {
  std::string method = "tsdf";
  std::string hoppe_normals = "grid";
  int knn = 10;
  float voxel_m = 0.01f;
  float truncation_voxels = 4.0f;
  float z_max_m = 0.0f;
  bool no_masks = false;
  bool remove_floor = false;
  bool components = false;
  bool fill_holes = false;
  bool bilateral = false;
  bool temporal_median = false;
  bool no_flying_filter = false;
  bool no_stitch = false;
  int background_frames = 0;
  int min_component_triangles = 50;
  int taubin = 0;
  int target_triangles = 0;
  double sync_tolerance_ms = 20.0;
  std::string texture = "vertex";
  int atlas_size = 2048;
};

// Adds --method, --hoppe-normals, --knn, --voxel, --truncation, --z-max, --no-masks,
// --remove-floor, --components,
// --fill-holes, --bilateral, --temporal-median, --no-flying-filter, --no-stitch,
// --background-frames,
// --min-component, --taubin, --target-triangles, --sync-tolerance-ms.
void AddCaptureOptions(CLI::App* sub, CaptureOptions& options);
// Adds --texture and --atlas-size (commands that write textured meshes).
void AddTextureOptions(CLI::App* sub, CaptureOptions& options);
// kInvalidArgument naming the option for a bad --method or --texture.
Expected<pipeline::CaptureConfig> ToCaptureConfig(const CaptureOptions& options);

}  // namespace telemesh::app
