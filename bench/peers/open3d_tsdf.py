#!/usr/bin/env python3
"""Open3D 0.16 TSDF peer for `telemesh bench fusion`: integrates the same depth frames, intrinsics, poses, voxel
size, truncation and depth range as telemesh, and reports per-frame integration time and mesh extraction time.

Reads a frame list written by telemesh (one line per frame: 16-bit depth PNG path, then the 16 numbers of the
row-major camera-to-world matrix) so that both systems get exactly the same input: 7-Scenes' own PNGs (1000 units
per metre) or the simulated room's frames, which telemesh renders and writes as PNGs in a scratch folder (TUM's 5000
units per metre, true poses). Prints one JSON object on stdout; exits non-zero when the list holds no frame or a
PNG is not a 16-bit image of the given size.

  open3d_tsdf.py --frames FRAMES.txt --fx .. --fy .. --cx .. --cy .. --width .. --height .. \
                 --voxel 0.01 --trunc 0.04 --depth-scale 1000 --depth-max 4 --volume legacy|vbg|vbg-centred \
                 --mesh-out MESH.ply

--volume vbg-centred passes cx + 0.5 and cy + 0.5 to VoxelBlockGrid, which removes the half-pixel shift
Open3D 0.16's tensor integration has (docs/benchmarks.md, "Machine and peer facts"); vbg is the volume as shipped.
"""
import argparse
import json
import sys
import time

import numpy as np
import open3d as o3d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--frames', required=True)
    for k in ('fx', 'fy', 'cx', 'cy', 'voxel', 'trunc', 'depth_scale', 'depth_max'):
        ap.add_argument('--' + k.replace('_', '-'), dest=k, type=float, required=True)
    ap.add_argument('--width', type=int, required=True)
    ap.add_argument('--height', type=int, required=True)
    ap.add_argument('--volume', choices=('legacy', 'vbg', 'vbg-centred'), required=True)
    ap.add_argument('--mesh-out', required=True)
    a = ap.parse_args()

    frames = []
    with open(a.frames) as f:
        for line in f:
            parts = line.split()
            if len(parts) != 17:
                continue
            frames.append((parts[0], np.array([float(x) for x in parts[1:]]).reshape(4, 4)))
    if not frames:
        sys.exit(f'open3d_tsdf: {a.frames}: no frames')
    # Load every frame before timing: both systems are timed on integration alone.
    if a.volume == 'legacy':
        depths = [o3d.io.read_image(p) for p, _ in frames]
        shapes = [np.asarray(d).shape + (np.asarray(d).dtype,) for d in depths]
    else:
        depths = [o3d.t.io.read_image(p) for p, _ in frames]
        shapes = [tuple(d.as_tensor().shape[:2]) + (d.as_tensor().numpy().dtype,) for d in depths]
    for (path, _), shape in zip(frames, shapes):
        if shape[:2] != (a.height, a.width) or shape[-1] != np.uint16:
            sys.exit(f'open3d_tsdf: {path}: {shape}, expected a {a.width}x{a.height} 16-bit depth image')
    extrinsics = [np.linalg.inv(T) for _, T in frames]  # Open3D takes world-to-camera

    times = []
    if a.volume == 'legacy':
        intr = o3d.camera.PinholeCameraIntrinsic(a.width, a.height, a.fx, a.fy, a.cx, a.cy)
        vol = o3d.pipelines.integration.ScalableTSDFVolume(
            voxel_length=a.voxel, sdf_trunc=a.trunc,
            color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor)
        blank = o3d.geometry.Image(np.zeros((a.height, a.width, 3), dtype=np.uint8))
        for depth, ext in zip(depths, extrinsics):
            rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
                blank, depth, depth_scale=a.depth_scale, depth_trunc=a.depth_max, convert_rgb_to_intensity=False)
            t0 = time.perf_counter()
            vol.integrate(rgbd, intr, ext)
            times.append(1000 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        mesh = vol.extract_triangle_mesh()
        extract_ms = 1000 * (time.perf_counter() - t0)
    else:
        import open3d.core as o3c
        dev = o3c.Device('CPU:0')
        shift = 0.5 if a.volume == 'vbg-centred' else 0.0
        K = o3c.Tensor([[a.fx, 0, a.cx + shift], [0, a.fy, a.cy + shift], [0, 0, 1]], o3c.float64)
        vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=('tsdf', 'weight'), attr_dtypes=(o3c.float32, o3c.float32),
                                            attr_channels=((1), (1)), voxel_size=a.voxel, block_resolution=8,
                                            block_count=200000, device=dev)
        mult = a.trunc / a.voxel
        for depth, ext in zip(depths, extrinsics):
            E = o3c.Tensor(ext, o3c.float64)
            t0 = time.perf_counter()
            coords = vbg.compute_unique_block_coordinates(depth, K, E, a.depth_scale, a.depth_max, mult)
            vbg.integrate(coords, depth, K, E, a.depth_scale, a.depth_max, mult)
            times.append(1000 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        mesh = vbg.extract_triangle_mesh().to_legacy()
        extract_ms = 1000 * (time.perf_counter() - t0)
    o3d.io.write_triangle_mesh(a.mesh_out, mesh, write_ascii=False)
    json.dump({'volume': a.volume, 'frames': len(times), 'ms_per_frame': times, 'extract_ms': extract_ms,
               'vertices': len(mesh.vertices), 'triangles': len(mesh.triangles), 'mesh': a.mesh_out}, sys.stdout)
    print()


if __name__ == '__main__':
    main()
