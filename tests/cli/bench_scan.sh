#!/usr/bin/env bash
# telemesh bench scan --quick (no peers) on the shared 7-Scenes frames, the simulated room and a small
# simulated floor: every case writes its metrics, and they are what a working scanner measures (a
# trajectory within centimetres of the reference, scores in [0, 1], positive times, bounded memory).
# Skips, visibly, when the 7-Scenes data is absent.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
data=${TELEMESH_DATA:-$src/../shared/data}
[[ -d "$data/7scenes_redkitchen_tsdf500" ]] || { echo "skip 7scenes_redkitchen_tsdf500 not found: bench scan not run"; finish; }
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT

expect_rc 0 "bench scan --quick" -- "$bin" -q --threads 2 bench scan --quick --data "$data" --json "$d/scan.json"
python3 - "$d/scan.json" <<'PY' && pass "every case's metrics, within bounds" || fail "bench scan records"
import json, math, sys
j = json.load(open(sys.argv[1]))
r = {(x["case"], x["metric"], x.get("variant", "")): x["value"] for x in j["results"]}
def v(case, metric, variant=""):
    assert (case, metric, variant) in r, (case, metric, variant)
    return r[(case, metric, variant)]
for var in ("2cm", "1cm"):
    ate = v("7scenes_track", "ate_rmse_m", var)
    # Frame to model on the first 30 frames: about a centimetre (tests/pipeline); 5 cm is lost.
    assert math.isfinite(ate) and 0 <= ate < 0.05, (var, ate)
    assert v("7scenes_track", "rpe_rot_deg", var) < 2.0
    assert v("7scenes_track", "lost_frames", var) <= 4
    assert 0 < v("7scenes_track", "ms_per_frame", var) < v("7scenes_track", "track_integrate_ms", var)
assert v("room-kinect-v1_track", "ate_rmse_m", "2cm") < 0.05
assert v("7scenes_integrate_1cm", "ms_per_frame") > 0
assert v("7scenes_mesh_update_2cm", "mesh_ms_p90") >= v("7scenes_mesh_update_2cm", "mesh_ms") > 0
assert v("7scenes_extract_1cm", "extract_ms") > 0 and v("7scenes_extract_1cm", "triangles") > 10000
for case in ("room_map_1cm", "room-kinect-v1_map_1cm", "room-kinect-v1_map_5mm"):
    for m in ("fscore_1cm", "precision", "recall"):
        assert 0 <= v(case, m) <= 1, (case, m)
# Exact depth on true poses: the map is the room's surface (target 0.99 on the full run).
assert v("room_map_1cm", "fscore_1cm") > 0.9
# The small floor: a map of some area, in bounded memory, with its growth recorded for the plot.
assert v("floor_40m2_2cm", "area_m2") > 5
assert 0 < v("floor_40m2_2cm", "peak_rss_mb") < 2048
assert j["config"]["memory_growth"][0]["samples"], j["config"]["memory_growth"]
# No peers: no Open3D records.
assert all(x["system"] == "telemesh" for x in j["results"]), [x for x in j["results"] if x["system"] != "telemesh"][:1]
PY
finish
