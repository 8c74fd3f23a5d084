#!/usr/bin/env python3
"""Writes docs/benchmarks.md and its plots from the JSON results in docs/bench/ (see scripts/bench).

  bench_report.py RESULTS_DIR PAGE.md IMG_DIR

Nothing in the page is typed by hand: every figure comes from a results file, and the page says which command
and which machine produced it.
"""
import glob
import json
import os
import sys
from collections import OrderedDict

SCHEMA = """## JSON schema (a contract: extend, never rename)

`telemesh bench SUITE --json FILE` writes

```json
{"suite": "fusion",
 "machine": {"cpu": "...", "cores": 2, "threads": 2, "os": "...", "build": "Release", "version": "...", "git": "..."},
 "input": {...}, "config": {...},
 "results": [{"case": "7scenes_1cm", "system": "telemesh", "metric": "ms_per_frame", "value": 12.3, "unit": "ms"},
             {"case": "7scenes_1cm", "system": "open3d", "variant": "ScalableTSDFVolume", "metric": "...", ...}]}
```

`system` is `telemesh`, `open3d`, `pcl` or `seed-NNN`; a seed's published figure carries `"published": true` and is
never presented as measured. `variant` (optional) names the configuration of a system (e.g. Open3D's
`VoxelBlockGrid`). Metric names: `ms_per_frame` (median), `ms_per_frame_p90`, `fps`, `fscore_5mm`, `fscore_1cm`,
`chamfer_mm`, `accuracy_mm`, `completeness_mm`, `bytes_per_frame`, `mbit_per_s`, `latency_ms`, `ate_rmse_m`,
`rpe_trans_m`, `precision`, `recall`, `f1`, `peak_rss_mb`, `ratio_vs_<system>` (how many times faster telemesh is
than that system on the same case; against the peer's fastest variant that completed; the telepresence suite's
`config.ratios` names that variant and `config.peer_failures` the ones that failed), and suite-specific ones such as
`extract_ms`. Stage times of the capture pipeline (telepresence): `undistort_ms` (all depth clean-up, kept for
older files) and `depth_cleanup_ms` (the same time, named for it: undistortion, range gate, filters, flying
pixels), `segment_ms`, `fuse_ms` (the volume from every camera; `organized`: triangulation, also as
`triangulate_ms`), `mesh_ms` (marching cubes; `organized`: stitching, also as `stitch_ms`), `fuse_mesh_ms`,
`cleanup_ms`, `texture_ms` and `texture_ms_p90`. The codec suite: `bytes_per_frame`, `geometry_bytes`,
`appearance_bytes`, `mbit_per_s_30fps`, `encode_ms`, `decode_ms` (one thread), `codec_error_mm` (the largest vertex
displacement by the codec), `chamfer_mm_visible` and `fscore_5mm_visible` (the decoded mesh against the exact
surface the cameras see), `chamfer_mm_vs_undecoded` (real data), `texture_psnr_db` (decoded crops against the sent
ones). The stream suite: `cpu_ms_per_frame`, `core_share_at_30fps`, `latency_ms`, `latency_ms_p90` (capture to
decoded at a viewer), `frames_lost`, `sender_frame_rise` (the sender's median frame time with viewers over without,
minus 1), `max_viewer_lag_frames_p90`, `frames_tier_<n>`; its `demo` case: `achieved_fps` (frame sets sent per
second of the run, paced at 30), `source_ms` (the simulator's render per frame set), `process_cores` (the demo
process's CPU over the run: render, capture, texture, encode, audio, relay and, with the native viewer, its
decoding), `machine_cores` (every process on the machine, the browser's included, from /proc/stat), `viewer_frames`,
`viewer_frames_dropped`.
"""

# What each suite's cases are and what their accuracy is measured against, printed under its configuration.
SUITE_NOTES = {
    'fusion': (
        'Cases: `7scenes_1cm`, `7scenes_5mm` fuse real Kinect v1 frames of 7-Scenes redkitchen on its reference '
        'poses. 7-Scenes has no ground-truth surface, so its unsuffixed accuracy metrics (`fscore_5mm`, '
        '`fscore_1cm`, `chamfer_mm`, `accuracy_mm`, `completeness_mm`) are against telemesh\'s own 5 mm fusion of '
        'the same frames (4 cm truncation), and the same metrics ending in `_vs_open3d_ref` against Open3D\'s '
        '`ScalableTSDFVolume` with the same settings (only with `--peers`): read them as agreement between systems, '
        'not as accuracy. `room_1cm`, `room_5mm` (exact depth) and `room-kinect-v1_1cm`, `room-kinect-v1_5mm` '
        '(the Kinect v1 noise model) fuse the simulator\'s furnished room, seen by a hand-held Kinect v1 on its '
        'true trajectory, and are scored against ground truth: accuracy and precision from samples of each mesh to '
        'the room\'s exact triangles, completeness and recall from samples of the part of them some frame saw (the '
        'room split into 2 cm triangles, cut to those seen by every 10th frame\'s exact depth within 4 m) to the '
        'mesh. Every system gets the same depth, intrinsics, poses, depth range and truncation; Open3D reads the '
        'frames as 16-bit PNGs; each Open3D volume meshes with its own defaults (`VoxelBlockGrid`: voxels of weight >= 3), and '
        'a variant that aborts (0.16\'s `VoxelBlockGrid` extraction sometimes fails an internal assertion on the noisy '
        'room) has no records. `ratio_vs_open3d` is against the fastest Open3D variant that completed on the '
        'case.'),
}

SUITE_NOTES['codec'] = (
    'Cases: `studio/tiers`, the simulated studio person (two Kinect v2 front/back, 1920x1080 colour, noise on, '
    'every frame set scored) through each tier of the stream ladder as the sender encodes it and a viewer decodes '
    'it (receiver-side UVs and normals included in `decode_ms`), scored against the exact surface the cameras see; '
    '`uva-person/tiers`, the real person (uva_kinect_person_360, frames k and k + 50 as a front/back rig), scored '
    'against its own undecoded mesh; `studio-5mm/backends`, the 5 mm studio mesh with vertex colours through every '
    'geometry backend, the seeds\' lossless baselines (seed 000: raw + LZF, seed 003: raw + zlib, as telemesh '
    'implements them), Draco at its encoder\'s default quantization and meshoptimizer\'s codecs on the unquantized '
    'float vertices (both libraries with their defaults); seed 000 Table 2\'s published bytes per frame (mesh, '
    'texture and audio) beside them. Encode and decode times are on one thread, best of three per frame.')
SUITE_NOTES['stream'] = (
    'A relay in the same process on 127.0.0.1, a sender (WebSocket, as a browser would connect) at 30 fps from '
    'rendered studio frame sets (two Kinect v2, 1920x1080 colour) and loopback viewers on their own threads. '
    '`sender`: the sender\'s frame time (capture, texture and encode of the tiers its controller picks) and its '
    'CPU time per frame set (all threads) as a share of one core; `latency`: capture to decoded at one viewer, on '
    'the relay\'s clock; `fanout`: 31 viewers that receive without decoding plus one that decodes, against the '
    'sender alone, and again with one more viewer reading at 1 Mbit/s. `demo`: what `telemesh demo` runs, live (the '
    'simulator renders each frame set as it goes, colour at half size, 960x540, the default tiers, `tone:chirp` '
    'audio) with one viewer: a native one that decodes every frame (`latency_ms`: capture to decoded), or the web '
    'viewer (web/dist) in headless Chromium with software WebGL (`latency_ms`: capture to the relay\'s write to the '
    'browser). Everything shares the 2 cores.')

SUITE_NOTES['scan'] = (
    'Room scanning (`telemesh scan`, docs/scanning.md). Tracking cases (`*_track*`): `pipeline::ScanPipeline` '
    'frame to model (raycast of the map at half resolution, point-to-plane plus photometric Gauss-Newton, loop '
    'closure on) from the first frame\'s reference pose; `ate_rmse_m` after a rigid alignment and `rpe_*` over one '
    'frame against the dataset\'s reference poses (7-Scenes: its KinectFusion poses, pseudo ground truth) or the '
    'simulator\'s exact ones; `ms_per_frame` is raycast plus tracking, `track_integrate_ms` adds the integration. '
    'Open3D 0.16\'s RGB-D odometry (legacy, frame to frame; hybrid and colour Jacobians) takes seconds per 640x480 '
    'pair here, so it tracks only the first frames (`*_first40`), beside telemesh\'s figures on the same frames of '
    'the same run. Integration (`*_integrate_*`): the scan\'s map engine with the reference poses, depth only, '
    'against Open3D\'s volumes on the same depth. Mesh: `mesh_ms`, the block mesh store\'s update of one frame\'s '
    'dirty blocks; `extract_ms`, marching cubes over the whole map. Map accuracy (`room*_map_*`): the scan\'s map '
    'at the simulator\'s poses scored against the room\'s exact surface as in `bench fusion`. Memory '
    '(`floor_*`): `telemesh scan` of the simulated floor of rooms in a child process, peak resident memory and its '
    'growth with the area mapped (plot); voxblox\'s published 609-673 MB is for one room at 2 cm.')

SUITE_NOTES['fleet'] = (
    'Fleet mapping (docs/fleet.md). Ground segmentation per Lidar scan on one thread: `hdl-32e sim`, 30 '
    'revolutions of the simulated fleet\'s HDL-32E (range noise and dropouts on), scored against the simulator\'s '
    'per-point labels; `isprs airborne`, the 15 ISPRS filter-test samples (airborne, not ring-structured), scored '
    'against their bare-earth subsets. `vertical-line` is seed 003 Algorithm 1, `patch-planes` our plane-per-patch '
    'method (it also takes unordered points); PCL 1.13\'s `ProgressiveMorphologicalFilter` runs on the same points '
    'in its own process with the settings in the config (5 of the simulated scans: it takes seconds per scan). '
    '`segment_ms` is the median, `ratio_vs_pcl` PCL\'s median over ours. '
    'The pipeline runs on a fleet log written first by the simulator (`fleet_log` in the input: 3 robots, 20 s, '
    'Lidar at 10 Hz, cameras at 2 Hz; kept in the temporary folder and reused). `fleet log robot 0`: '
    '`reconstruct_ms` is one reconstruction worker\'s time per scan (decode, world coordinates, node loads, merge, '
    'views, stores: in-process queues, a SQLite store), `store_ms` its map-store part, `add_scan_ms` '
    '`TerrainBuilder::AddScan` alone on the same segmented scans, `save_state_ms` and `write_view_ms` the builder '
    'saving the states and writing the views of the `dirty_nodes` each scan changed (the worker does both for every '
    'changed node inside its store step, so they are part of `store_ms`); seed 003 published 35 ms. `uplink per robot`: '
    'bytes each robot client published per second of robot time at the default 2 images per second, split into '
    'the Lidar (the codec) and the JPEG images, beside float xyz with zstd alone (`baseline`). `sending policy '
    'robot 0`: viewer payloads written by seed 003\'s sending policy against refreshing every update, on the same '
    'scans; `ratio_saved` is the share of view bytes saved. `redis workers`: a redis-server of its own on '
    '127.0.0.1, the log\'s scans published first, then N worker processes per role (`telemesh fleet worker`); '
    '`scans_per_s` from their start until both groups are done; `latency_ms` is robot 0 sending one scan at a time '
    'to idle workers, from its publish until both groups acknowledged it (a scan is acknowledged after its node '
    'updates are stored; views follow the sending policy). `sustained`: the robots in real time from the log in '
    'one process (`fleet::RunFleet`, one worker thread per role), the backlog (entries undelivered or pending in '
    'both groups) sampled once a second while the robots run: its maximum, its last value, its least-squares slope '
    '(plot) and the time to drain it after the robots stopped.')

TIME_METRICS = ('ms_per_frame', 'ms_per_frame_p90', 'extract_ms')
ACCURACY_METRICS = ('fscore_5mm', 'fscore_1cm', 'chamfer_mm', 'accuracy_mm', 'completeness_mm')


def fmt(v):
    if isinstance(v, float):
        if v == 0:
            return '0'
        if abs(v) >= 100:
            return f'{v:.0f}'
        if abs(v) >= 10:
            return f'{v:.1f}'
        if abs(v) >= 1:
            return f'{v:.2f}'
        return f'{v:.3f}'
    return str(v)


def label(r):
    s = r['system']
    if r.get('variant'):
        s += f" ({r['variant']})"
    if r.get('published'):
        s += ' [published]'
    return s


def suite_section(doc, img_dir, page_dir):
    suite = doc['suite']
    m = doc['machine']
    out = [f"## {suite}\n"]
    cfg = doc.get('config', {})
    quick = ' --quick' if cfg.get('quick') else ''
    peers = ' --peers' if cfg.get('peers') else ''
    out.append(f"Command: `telemesh --threads {m.get('threads')} bench {suite}{peers}{quick} --json "
               f"docs/bench/{suite}.json` (run by `scripts/bench`).  ")
    out.append(f"Machine: {m.get('cpu')}, {m.get('cores')} cores, {m.get('threads')} threads; {m.get('os')}; "
               f"{m.get('build')} build, git {m.get('git')}.  ")
    if doc.get('input'):
        out.append('Input: ' + ', '.join(f'{k} {v}' for k, v in doc['input'].items()) + '.  ')
    if cfg:
        # Series (the memory growth) are plotted, not listed.
        out.append('Configuration: ' + ', '.join(f'{k} {v}' for k, v in cfg.items()
                                                if k not in ('memory_growth', 'backlog_series')) + '.')
    if suite in SUITE_NOTES:
        out.append('')
        out.append(SUITE_NOTES[suite])
    out.append('')
    cases = OrderedDict()
    for r in doc['results']:
        cases.setdefault(r['case'], []).append(r)
    for case, rows in cases.items():
        metrics = list(OrderedDict.fromkeys(r['metric'] for r in rows))
        systems = list(OrderedDict.fromkeys(label(r) for r in rows))
        table = {(label(r), r['metric']): r for r in rows}
        units = {r['metric']: r.get('unit', '') for r in rows}
        out.append(f"### {case}\n")
        out.append('| system | ' + ' | '.join(f"{mm} ({units[mm]})" if units[mm] else mm for mm in metrics) + ' |')
        out.append('|---|' + '---|' * len(metrics))
        for s in systems:
            out.append(f'| {s} | ' + ' | '.join(fmt(table[(s, mm)]['value']) if (s, mm) in table else ''
                                                for mm in metrics) + ' |')
        out.append('')
    plots = make_plots(doc, img_dir)
    for p in plots:
        out.append(f"![{os.path.basename(p)}]({os.path.relpath(p, page_dir)})\n")
    return '\n'.join(out)


def make_plots(doc, img_dir):
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    made = []
    for kind, metrics in (('time', ('ms_per_frame',)), ('accuracy', ('fscore_1cm', 'fscore_5mm'))):
        rows = [r for r in doc['results'] if r['metric'] in metrics]
        if not rows:
            continue
        cases = list(OrderedDict.fromkeys(r['case'] for r in rows))
        systems = list(OrderedDict.fromkeys(label(r) for r in rows))
        bars = {}
        for metric in metrics:
            names, values = [], []
            for c in cases:
                for s in systems:
                    v = [r['value'] for r in rows if r['case'] == c and label(r) == s and r['metric'] == metric]
                    if v:
                        names.append(f'{c}: {s}')
                        values.append(v[0])
            bars[metric] = (names, values)
        tallest = max(len(n) for n, _ in bars.values())
        fig, axes = plt.subplots(1, len(metrics), figsize=(6 * len(metrics), 0.8 + 0.22 * tallest), squeeze=False)
        for ax, metric in zip(axes[0], metrics):
            names, values = bars[metric]
            colors = ['tab:blue' if n.split(': ', 1)[1].startswith('telemesh') else 'tab:gray' for n in names]
            ax.barh(range(len(values)), values, color=colors)
            ax.set_yticks(range(len(values)))
            ax.set_yticklabels(names, fontsize=7)
            ax.invert_yaxis()
            positive = [v for v in values if v > 0]
            # Times spanning orders of magnitude (a peer taking seconds beside milliseconds) need a log axis.
            log = kind == 'time' and positive and max(positive) / min(positive) > 100
            if log:
                ax.set_xscale('log')
            unit = next((r.get('unit') for r in rows if r['metric'] == metric), '')
            xlabel = f'{metric} ({unit})' if unit else metric
            ax.set_xlabel(xlabel + (', log scale' if log else ''))
            for i, v in enumerate(values):
                ax.text(v, i, f' {fmt(v)}', va='center', fontsize=7)
        m = doc['machine']
        fig.suptitle(f"telemesh bench {doc['suite']} — {m.get('cpu')}, {m.get('threads')} threads", fontsize=9)
        fig.tight_layout()
        path = os.path.join(img_dir, f"{doc['suite']}_{kind}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        made.append(path)
    growth = doc.get('config', {}).get('memory_growth')
    if growth:
        # Resident memory while a large floor is scanned, against the area mapped so far.
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for run in growth:
            xs = [p['footprint_m2'] for p in run['samples']]
            ys = [p['rss_mb'] for p in run['samples']]
            ax.plot(xs, ys, marker='.', label=run['label'])
        limit = doc.get('config', {}).get('memory_limit_mb')
        if limit:
            ax.axhline(limit, color='tab:red', linestyle='--', linewidth=1, label=f'target {limit} MB')
        ax.set_xlabel('floor area mapped (m²)')
        ax.set_ylabel('resident memory (MiB)')
        ax.legend(fontsize=7)
        m = doc['machine']
        ax.set_title(f"telemesh scan memory — {m.get('cpu')}", fontsize=8)
        fig.tight_layout()
        path = os.path.join(img_dir, f"{doc['suite']}_memory.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        made.append(path)
    series = doc.get('config', {}).get('backlog_series')
    if series:
        # The sustained fleet's backlog while the robots run.
        fig, ax = plt.subplots(figsize=(6, 3.6))
        ax.plot([p['t_s'] for p in series], [p['backlog'] for p in series], marker='.')
        ax.set_xlabel('time (s)')
        ax.set_ylabel('backlog (entries)')
        m = doc['machine']
        ax.set_title(f"telemesh fleet sustained backlog — {m.get('cpu')}", fontsize=8)
        fig.tight_layout()
        path = os.path.join(img_dir, f"{doc['suite']}_backlog.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        made.append(path)
    return made

# What the machine and the peer libraries do that the figures depend on: measured here, cited by the code's
# comments as docs/benchmarks.md, "Machine and peer facts".
FACTS = """## Machine and peer facts

Measured on this machine kind (2 cores, 24 GiB, a virtual machine); the suites are built around them.

- **First touch of memory is expensive.** The first write to a fresh 4 KiB page costs about 10 µs (a 256 MiB buffer:
  640 ms on first touch, 9 ms on the second pass). telemesh allocates per-frame buffers once and reuses them; a peer
  that allocates a fresh cloud per frame pays for it (PCL's back-projection: 12 ms into a fresh cloud, 0.35 ms into a
  reused one).
- **The allocator.** glibc returns memory to the system and then faults it in again. Every peer is run twice, with
  glibc's defaults and with `MALLOC_TRIM_THRESHOLD_=68719476736 MALLOC_MMAP_THRESHOLD_=33554432
  MALLOC_TOP_PAD_=268435456` (variant suffix `, tuned malloc`), and ratios are taken against its faster run (PCL's
  `OrganizedFastMesh` went from about 98 ms to 19 ms per frame that way, Open3D's legacy integration from 61 to 39 ms).
- **Ratios** (`ratio_vs_<system>`) are against the peer's fastest variant that completed on the same case; which
  variant that was, and which variants failed, is in the suite's `config`.
- **Open3D 0.16 (Debian).** Its `VoxelBlockGrid` shifts surfaces by about half a pixel (2–4 mm at 2–4 m); passing
  cx and cy + 0.5 removes it, and the suites report it both as shipped and corrected. The legacy volume and
  `VoxelBlockGrid` run in separate processes: in one process on 2 cores, legacy integration ran about 100× slower
  after `VoxelBlockGrid` had run. Its tensor RGB-D odometry is not implemented on the CPU for these types (use the
  legacy odometry). Its `RaycastingScene` leaves Embree's ray mask at 0 (Debian's Embree 3 is built with masks on),
  so it returns no hits, and `compute_distance` aborts on a mesh with zero-area triangles.
- **PCL 1.13's `MarchingCubesHoppe`** takes 71–96 s for one 640×480 frame: its peer run gets a subsample and a time
  limit, and reports both.
- **Mesh metrics measure to the surface**, not between sample sets: two sets of 200k samples of the same room mesh
  are 5.8 mm apart in Chamfer (F@1cm 0.92), a floor that hides every real difference. One mesh is sampled and the
  exact closest point taken on the other's triangles.
- **Depth discontinuities poison odometry and ICP.** On a synthetic room Open3D's hybrid odometry drifted to 3.7 cm
  ATE on raw depth and 1.2 mm with the pixels at depth edges removed.
- **Two cores.** Every figure states its thread count. Only the Release build is benchmarked: the sanitizer build
  ran the 7-Scenes fusion 5–7× slower.
- **The machine's limits**, for judging a kernel: a STREAM-style triad reaches 64 GB/s on 2 threads and 34 GB/s on
  one; two cores of 8-wide AVX2 FMA at 2.1 GHz give about 67 GFLOP/s. A 640×480 TSDF update at 1 cm touches about
  0.8 M voxels, so its floor is a few tenths of a millisecond.
"""


def gbench_section(path):
    doc = json.load(open(path))
    name = os.path.basename(path).replace('.gbench.json', '')
    ctx = doc.get('context', {})
    out = [f"## {name} (Google Benchmark)\n",
           f"Command: `build/bench/*/{name} --benchmark_min_time=1` (run by `scripts/bench`).  ",
           f"Machine: {ctx.get('num_cpus')} CPUs at {ctx.get('mhz_per_cpu')} MHz, library build "
           f"{ctx.get('library_build_type')}; {ctx.get('date')}.\n",
           '| benchmark | real time | CPU time | items per second |', '|---|---|---|---|']
    for b in doc.get('benchmarks', []):
        ips = b.get('items_per_second')
        out.append(f"| `{b['name']}` | {fmt(float(b['real_time']))} {b['time_unit']} | "
                   f"{fmt(float(b['cpu_time']))} {b['time_unit']} | {fmt(ips / 1e6) + ' M' if ips else ''} |")
    out.append('')
    return '\n'.join(out)


def main():
    results, page, img_dir = sys.argv[1], sys.argv[2], sys.argv[3]
    os.makedirs(img_dir, exist_ok=True)
    page_dir = os.path.dirname(os.path.abspath(page))
    parts = ['# Benchmarks\n',
             'Generated by `scripts/bench` from the JSON files in `docs/bench/`; do not edit by hand. Every figure '
             'comes from `telemesh bench SUITE` (Release build) or a Google Benchmark in `bench/`, on the machine '
             'its section names. Peers run on the same frames, intrinsics, poses, voxel size, truncation and '
             'thread count, in the same run; each peer is also run with the allocator settings that suit it best '
             '(see "Machine and peer facts" below) and compared at its better figure.\n', SCHEMA, FACTS]
    for path in sorted(glob.glob(os.path.join(results, '*.json'))):
        if path.endswith('.gbench.json'):
            continue
        parts.append(suite_section(json.load(open(path)), img_dir, page_dir))
    for path in sorted(glob.glob(os.path.join(results, '*.gbench.json'))):
        parts.append(gbench_section(path))
    with open(page, 'w') as f:
        f.write('\n'.join(parts))
    print(f'bench_report: wrote {page}')


if __name__ == '__main__':
    main()
