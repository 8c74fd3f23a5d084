#include "capture_options.hpp"

namespace telemesh::app {

void AddCaptureOptions(CLI::App* sub, CaptureOptions& o) {
  sub->add_option("--method", o.method,
                  "Surface method: tsdf, occupancy (seed 002), hoppe (seed 000) or organized "
                  "(seed 001)")
      ->default_val(o.method);
  sub->add_option("--hoppe-normals", o.hoppe_normals,
                  "hoppe: point normals from the depth grid (grid), or k-nearest-neighbour planes "
                  "oriented by a spanning tree as Hoppe (knn-tree) or towards the camera "
                  "(knn-sensor)")
      ->default_val(o.hoppe_normals);
  sub->add_option("--knn", o.knn, "Neighbours per point for --hoppe-normals knn-*")
      ->default_val(o.knn)
      ->check(CLI::Range(3, 64));
  sub->add_option("--voxel", o.voxel_m, "Voxel size in metres (tsdf, occupancy, hoppe)")
      ->default_val(o.voxel_m)
      ->check(CLI::Range(0.002f, 0.05f));
  sub->add_option("--truncation", o.truncation_voxels, "TSDF truncation in voxels")
      ->default_val(o.truncation_voxels)
      ->check(CLI::Range(1.0f, 20.0f));
  sub->add_option("--z-max", o.z_max_m,
                  "Keep only depth nearer than this many metres (seed 002; 0 = off)")
      ->default_val(o.z_max_m)
      ->check(CLI::NonNegativeNumber);
  sub->add_flag("--no-masks", o.no_masks,
                "Ignore the masks frames carry (dataset masks, the simulator's body index)");
  sub->add_flag("--remove-floor", o.remove_floor, "Remove the floor plane (RANSAC, z-up world)");
  sub->add_flag("--components", o.components,
                "Keep only people-sized depth-connected components (Kinect-style body index)");
  sub->add_flag("--fill-holes", o.fill_holes, "Fill small depth holes (seed 000 eq. 1)");
  sub->add_flag("--bilateral", o.bilateral, "Bilateral-filter the depth");
  sub->add_flag("--temporal-median", o.temporal_median, "3-frame temporal median of the depth");
  sub->add_flag("--no-flying-filter", o.no_flying_filter, "Keep flying pixels at depth edges");
  sub->add_flag(
      "--no-stitch", o.no_stitch,
      "organized: leave the gap between the cameras' meshes open (seed 001 as published)");
  sub->add_option("--background-frames", o.background_frames,
                  "Learn the background from the first N frames (an empty scene) and remove it")
      ->default_val(o.background_frames)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--min-component", o.min_component_triangles,
                  "Remove mesh components with fewer triangles (0 = keep all)")
      ->default_val(o.min_component_triangles)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--taubin", o.taubin, "Taubin smoothing iterations (0 = none)")
      ->default_val(o.taubin)
      ->check(CLI::Range(0, 100));
  sub->add_option("--target-triangles", o.target_triangles,
                  "Decimate each mesh to about this many triangles (0 = no decimation)")
      ->default_val(o.target_triangles)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--sync-tolerance-ms", o.sync_tolerance_ms,
                  "Warn about cameras captured farther than this from their frame set's time")
      ->default_val(o.sync_tolerance_ms)
      ->check(CLI::NonNegativeNumber);
}

void AddTextureOptions(CLI::App* sub, CaptureOptions& o) {
  sub->add_option("--texture", o.texture,
                  "Texture: vertex (per-vertex colour), views (best-view UVs into the cameras' "
                  "tiled images), atlas (baked atlas) or none")
      ->default_val(o.texture);
  sub->add_option("--atlas-size", o.atlas_size,
                  "Side of the baked atlas in pixels (--texture atlas)")
      ->default_val(o.atlas_size)
      ->check(CLI::Range(16, 16384));
}

Expected<pipeline::CaptureConfig> ToCaptureConfig(const CaptureOptions& o) {
  pipeline::CaptureConfig c;
  auto method = pipeline::ParseSurfaceMethod(o.method);
  if (!method) return MakeError(method.error().code, "--" + method.error().message);
  c.method = *method;
  auto normals = pipeline::ParseHoppeNormals(o.hoppe_normals);
  if (!normals) return MakeError(normals.error().code, "--" + normals.error().message);
  c.hoppe_normals = *normals;
  c.tangent_planes.k = o.knn;
  c.voxel_m = o.voxel_m;
  c.truncation_voxels = o.truncation_voxels;
  c.segmentation.z_max_m = o.z_max_m;
  c.segmentation.use_masks = !o.no_masks;
  c.segmentation.remove_floor = o.remove_floor;
  c.segmentation.components = o.components;
  c.depth.fill_holes = o.fill_holes;
  c.depth.bilateral = o.bilateral;
  c.depth.temporal_median = o.temporal_median;
  c.depth.remove_flying_pixels = !o.no_flying_filter;
  c.stitch = !o.no_stitch;
  c.cleanup.min_component_triangles = static_cast<std::size_t>(o.min_component_triangles);
  c.cleanup.taubin_iterations = o.taubin;
  c.cleanup.target_triangles = static_cast<std::size_t>(o.target_triangles);
  c.sync_tolerance_ms = o.sync_tolerance_ms;
  auto texture = texture::ParseTextureMode(o.texture);
  if (!texture) return MakeError(texture.error().code, "--" + texture.error().message);
  c.texture.mode = *texture;
  c.texture.atlas.size_px = o.atlas_size;
  return c;
}

}  // namespace telemesh::app
