#!/usr/bin/env python3
"""Open3D 0.16 per-frame TSDF peer for `telemesh bench telepresence`: for every frame set, a fresh volume, every
camera of the set integrated, the triangle mesh extracted; integration and extraction timed separately.

Reads the list telemesh writes (one line per camera of a frame set; '#' lines are comments):

  SET CAMERA DEPTH.png FX FY CX CY WIDTH HEIGHT UNITS_PER_M  T00 T01 ... T33

DEPTH.png is the depth telemesh's pipeline fused for that camera (undistorted, cleaned, masked: pixels outside the
person are 0), the intrinsics are the undistorted camera's, T the row-major camera-to-world matrix. Every depth image
is loaded before anything is timed. The first --warmup sets are run once untimed (telemesh warms up the same way).
Prints one JSON object on stdout; writes the meshes of the sets named by --save-sets as DIR/set_<n>.ply.

  open3d_capture.py --list LIST.txt --voxel 0.005 --trunc 0.02 --depth-max 4.5 --volume legacy|vbg|vbg-centred \
                    [--warmup 3] [--save-sets 5,15] [--mesh-dir DIR]

--volume legacy is ScalableTSDFVolume; vbg is VoxelBlockGrid as shipped, vbg-centred passes cx + 0.5 and cy + 0.5,
which removes the half-pixel shift Open3D 0.16's tensor integration has (docs/benchmarks.md, "Machine and peer facts"). Run the legacy volume and
VoxelBlockGrid in separate processes (legacy integration slows down after VBG ran in the same process).
"""
import argparse
import collections
import json
import os
import sys
import time

import numpy as np
import open3d as o3d


def read_list(path):
    sets = collections.OrderedDict()
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if line.startswith('#') or not line.strip():
                continue
            p = line.split()
            if len(p) != 26:
                sys.exit(f'{path}:{n}: expected 26 fields, found {len(p)}')
            cam = {'path': p[2], 'fx': float(p[3]), 'fy': float(p[4]), 'cx': float(p[5]), 'cy': float(p[6]),
                   'width': int(p[7]), 'height': int(p[8]), 'scale': float(p[9]),
                   'T': np.array([float(x) for x in p[10:]]).reshape(4, 4)}
            sets.setdefault(int(p[0]), []).append(cam)
    return sets


class Legacy:
    def __init__(self, a):
        self.a = a

    def load(self, cam):
        depth = o3d.io.read_image(cam['path'])
        blank = o3d.geometry.Image(np.zeros((cam['height'], cam['width'], 3), dtype=np.uint8))
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            blank, depth, depth_scale=cam['scale'], depth_trunc=self.a.depth_max, convert_rgb_to_intensity=False)
        intr = o3d.camera.PinholeCameraIntrinsic(cam['width'], cam['height'], cam['fx'], cam['fy'], cam['cx'],
                                                 cam['cy'])
        return rgbd, intr, np.linalg.inv(cam['T'])  # Open3D takes world-to-camera

    def run(self, cams):
        vol = o3d.pipelines.integration.ScalableTSDFVolume(
            voxel_length=self.a.voxel, sdf_trunc=self.a.trunc,
            color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor)
        t0 = time.perf_counter()
        for rgbd, intr, ext in cams:
            vol.integrate(rgbd, intr, ext)
        t1 = time.perf_counter()
        mesh = vol.extract_triangle_mesh()
        t2 = time.perf_counter()
        return 1000 * (t1 - t0), 1000 * (t2 - t1), mesh


class BlockGrid:
    def __init__(self, a):
        import open3d.core as o3c
        self.o3c = o3c
        self.a = a
        self.shift = 0.5 if a.volume == 'vbg-centred' else 0.0
        self.dev = o3c.Device('CPU:0')

    def load(self, cam):
        o3c = self.o3c
        depth = o3d.t.io.read_image(cam['path'])
        K = o3c.Tensor([[cam['fx'], 0, cam['cx'] + self.shift], [0, cam['fy'], cam['cy'] + self.shift], [0, 0, 1]],
                       o3c.float64)
        return depth, K, o3c.Tensor(np.linalg.inv(cam['T']), o3c.float64), cam['scale']

    def run(self, cams):
        o3c = self.o3c
        vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=('tsdf', 'weight'), attr_dtypes=(o3c.float32, o3c.float32),
                                            attr_channels=((1), (1)), voxel_size=self.a.voxel, block_resolution=8,
                                            block_count=10000, device=self.dev)
        mult = self.a.trunc / self.a.voxel
        t0 = time.perf_counter()
        for depth, K, E, scale in cams:
            coords = vbg.compute_unique_block_coordinates(depth, K, E, scale, self.a.depth_max, mult)
            vbg.integrate(coords, depth, K, E, scale, self.a.depth_max, mult)
        t1 = time.perf_counter()
        # The default weight threshold (3) needs three observations of a voxel; a frame set has one per
        # camera, and the legacy volume extracts wherever the weight is above 0.
        mesh = vbg.extract_triangle_mesh(weight_threshold=0.5).to_legacy()
        t2 = time.perf_counter()
        return 1000 * (t1 - t0), 1000 * (t2 - t1), mesh


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--list', required=True)
    for k in ('voxel', 'trunc', 'depth_max'):
        ap.add_argument('--' + k.replace('_', '-'), dest=k, type=float, required=True)
    ap.add_argument('--volume', choices=('legacy', 'vbg', 'vbg-centred'), default='legacy')
    ap.add_argument('--warmup', type=int, default=3)
    ap.add_argument('--save-sets', default='')
    ap.add_argument('--mesh-dir', default='')
    a = ap.parse_args()
    save = {int(s) for s in a.save_sets.split(',') if s}
    if save and not a.mesh_dir:
        sys.exit('--save-sets needs --mesh-dir')

    sets = read_list(a.list)
    peer = Legacy(a) if a.volume == 'legacy' else BlockGrid(a)
    loaded = [(n, [peer.load(c) for c in cams]) for n, cams in sets.items()]
    for _, cams in loaded[:a.warmup]:
        peer.run(cams)
    # fuse_ms: integration of every camera of the set; mesh_ms: extraction (telemesh's names).
    out = {'volume': a.volume, 'sets': [], 'fuse_ms': [], 'mesh_ms': [], 'triangles': [], 'meshes': {}}
    for n, cams in loaded:
        integrate_ms, extract_ms, mesh = peer.run(cams)
        out['sets'].append(n)
        out['fuse_ms'].append(integrate_ms)
        out['mesh_ms'].append(extract_ms)
        out['triangles'].append(len(mesh.triangles))
        if n in save:
            path = os.path.join(a.mesh_dir, f'set_{n}.ply')
            o3d.io.write_triangle_mesh(path, mesh, write_ascii=False)
            out['meshes'][str(n)] = path
    json.dump(out, sys.stdout)
    print()


if __name__ == '__main__':
    main()
