#!/usr/bin/env python3
"""Open3D's computation of the surface metrics, for tests/eval/open3d_agreement_test.cpp.

  open3d_metrics.py PRED.ply REF.ply PRED_SAMPLES.ply REF_SAMPLES.ply T1 [T2 ...]

Distances from each sample set to the other mesh come from Open3D's RaycastingScene.compute_distance (exact
point-to-triangle distance); prints {"accuracy_mean", "completeness_mean", "chamfer", "scores": [[t, p, r, f], ...]}.
"""
import json
import sys

import numpy as np
import open3d as o3d


def distances(points, mesh):
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    q = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
    return scene.compute_distance(q).numpy().astype(np.float64)


def main():
    pred = o3d.io.read_triangle_mesh(sys.argv[1])
    ref = o3d.io.read_triangle_mesh(sys.argv[2])
    pred_s = np.asarray(o3d.io.read_point_cloud(sys.argv[3]).points)
    ref_s = np.asarray(o3d.io.read_point_cloud(sys.argv[4]).points)
    thresholds = [float(t) for t in sys.argv[5:]]
    p2r = distances(pred_s, ref)
    r2p = distances(ref_s, pred)
    scores = []
    for t in thresholds:
        p = float(np.mean(p2r <= t))
        r = float(np.mean(r2p <= t))
        f = 2 * p * r / (p + r) if p + r > 0 else 0.0
        scores.append([t, p, r, f])
    json.dump({'accuracy_mean': float(p2r.mean()), 'completeness_mean': float(r2p.mean()),
               'chamfer': float(0.5 * (p2r.mean() + r2p.mean())), 'scores': scores}, sys.stdout)
    print()


if __name__ == '__main__':
    main()
