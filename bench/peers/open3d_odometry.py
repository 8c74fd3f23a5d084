#!/usr/bin/env python3
"""Open3D 0.16 RGB-D odometry peer for `telemesh bench scan`: tracks the same frames frame to frame with Open3D's
legacy RGB-D odometry (Steinbruecker et al. 2011 colour term; the hybrid term of Park et al. 2017 adds depth) and
reports the time of each frame pair and the chained camera poses.

Reads a frame list written by telemesh (one line per frame: 16-bit depth PNG path, colour image path), loads every
frame before timing, then for frame i >= 1 times one compute_rgbd_odometry(frame i, frame i - 1) call from the
identity (the RGBD images are made before timing: the time is the odometry alone). Poses are chained from frame 0
(T_first_cam of frame 0 is the identity); a pair Open3D reports as failed keeps the previous pose and is listed in
"failed". Prints one JSON object on stdout; exits non-zero when the list holds fewer than two frames or an image
is not of the given size.

  open3d_odometry.py --list FRAMES.txt --fx .. --fy .. --cx .. --cy .. --width .. --height .. \\
                     --depth-scale 1000 --depth-max 4 --jacobian hybrid|color [--frames N]

The tensor odometry (t.pipelines.odometry, point-to-plane among its methods) is not offered: Open3D 0.16 does not
implement its bilateral depth filter on the CPU for float depth (docs/benchmarks.md, "Machine and peer facts").
"""
import argparse
import json
import sys
import time

import numpy as np
import open3d as o3d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--list', required=True)
    for k in ('fx', 'fy', 'cx', 'cy', 'depth_scale', 'depth_max'):
        ap.add_argument('--' + k.replace('_', '-'), dest=k, type=float, required=True)
    ap.add_argument('--width', type=int, required=True)
    ap.add_argument('--height', type=int, required=True)
    ap.add_argument('--jacobian', choices=('hybrid', 'color'), required=True)
    ap.add_argument('--frames', type=int, default=0, help='use only the first N frames of the list (0 = all)')
    a = ap.parse_args()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

    paths = []
    with open(a.list) as f:
        for line in f:
            parts = line.split()
            if len(parts) == 2:
                paths.append(parts)
    if a.frames > 0:
        paths = paths[:a.frames]
    if len(paths) < 2:
        sys.exit(f'open3d_odometry: {a.list}: {len(paths)} frames, need at least 2')

    images = []
    for depth_path, color_path in paths:
        depth = o3d.io.read_image(depth_path)
        color = o3d.io.read_image(color_path)
        d, c = np.asarray(depth), np.asarray(color)
        if d.shape != (a.height, a.width) or d.dtype != np.uint16:
            sys.exit(f'open3d_odometry: {depth_path}: {d.shape} {d.dtype}, expected a {a.width}x{a.height} '
                     '16-bit depth image')
        if c.shape[:2] != (a.height, a.width):
            sys.exit(f'open3d_odometry: {color_path}: {c.shape}, expected {a.width}x{a.height}')
        images.append(o3d.geometry.RGBDImage.create_from_color_and_depth(
            color, depth, depth_scale=a.depth_scale, depth_trunc=a.depth_max, convert_rgb_to_intensity=True))

    intr = o3d.camera.PinholeCameraIntrinsic(a.width, a.height, a.fx, a.fy, a.cx, a.cy)
    option = o3d.pipelines.odometry.OdometryOption()
    option.depth_max = a.depth_max
    jacobian = (o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm() if a.jacobian == 'hybrid'
                else o3d.pipelines.odometry.RGBDOdometryJacobianFromColorTerm())

    pose = np.eye(4)
    poses = [pose.reshape(-1).tolist()]
    times, failed = [], []
    for i in range(1, len(images)):
        t0 = time.perf_counter()
        ok, T_prev_cur, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            images[i], images[i - 1], intr, np.eye(4), jacobian, option)
        times.append(1000 * (time.perf_counter() - t0))
        if ok:
            pose = pose @ T_prev_cur
        else:
            failed.append(i)
        poses.append(pose.reshape(-1).tolist())
    json.dump({'jacobian': a.jacobian, 'frames': len(images), 'ms_per_pair': times, 'T_first_cam': poses,
               'failed': failed}, sys.stdout)
    print()


if __name__ == '__main__':
    main()
