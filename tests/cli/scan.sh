#!/usr/bin/env bash
# telemesh scan: the simulated room scanned by a tracked camera (mesh, trajectory, preview, stats),
# its recording rebuilt offline at a finer voxel, its map resumed, and clear errors for bad input.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
room='sim://room?seed=3'

expect_rc 0 "scan the room, recording and saving the map" -- "$bin" --threads 2 scan "$room" --frames 0:40 --out "$d/scan" --record --save-map --no-progress
expect_contains "ATE" "the log reports the error against the simulator's poses"
python3 - "$d/scan" <<'PY' && pass "mesh, trajectory, preview, map and stats; tracked within 2 cm" || fail "scan outputs"
import json, os, sys
d = sys.argv[1]
s = json.load(open(os.path.join(d, "stats.json")))
assert s["frames"] == 40 and s["lost_frames"] == 0, s
assert s["triangles"] > 10000, s["triangles"]
t = s["trajectory_vs_reference"]
assert t["matched"] == 40 and 0 < t["ate_rmse_m"] < 0.02, t
assert all(s["times_ms"][k]["median"] > 0 for k in ("frame", "track", "integrate")), s["times_ms"]
lines = [l for l in open(os.path.join(d, "trajectory.txt")) if l.strip() and not l.startswith("#")]
assert len(lines) == 40 and len(lines[0].split()) == 8, lines[:2]
for f in ("mesh.glb", "mesh.ply", "preview.png", "map.tmap", "recording/rig.json", "recording/trajectory.txt"):
    assert os.path.getsize(os.path.join(d, f)) > 200, f
rec = [l for l in open(os.path.join(d, "recording", "trajectory.txt")) if not l.startswith("#")]
assert len(rec) == 40, len(rec)
PY
expect_rc 0 "telemesh info reads the GLB" -- "$bin" info "$d/scan/mesh.glb"

expect_rc 0 "rebuild the recording at 1 cm" -- "$bin" --threads 2 reconstruct "$d/scan/recording" --static --voxel 0.01 --out "$d/rebuild" --no-progress
expect_contains "fusing at the 40 poses of" "the rebuild uses the poses the scan estimated"
python3 - "$d" <<'PY' && pass "the 1 cm rebuild has more triangles than the 2 cm scan" || fail "rebuild"
import json, os, sys
d = sys.argv[1]
a = json.load(open(os.path.join(d, "scan", "stats.json")))["triangles"]
b = json.load(open(os.path.join(d, "rebuild", "stats.json")))["mesh"]["triangles"]
assert b > 2 * a, (a, b)
PY

expect_rc 0 "resume the saved map" -- "$bin" --threads 2 scan "$room" --frames 40:55 --resume "$d/scan/map.tmap" --out "$d/resumed" --no-progress
expect_contains "resuming" "the log says the map is resumed"
python3 - "$d" <<'PY' && pass "the resumed map holds the saved blocks and more" || fail "resume"
import json, os, sys
d = sys.argv[1]
a = json.load(open(os.path.join(d, "scan", "stats.json")))
b = json.load(open(os.path.join(d, "resumed", "stats.json")))
assert b["resumed_from"].endswith("map.tmap") and b["lost_frames"] == 0, b
assert b["blocks"] >= a["blocks"], (a["blocks"], b["blocks"])
PY

expect_rc 0 "a swap radius keeps the scan going" -- "$bin" --threads 2 scan "$room" --frames 0:10 --swap-radius 7 --out "$d/swap" --no-progress
expect_rc 1 "a swap radius smaller than the depth range" -- "$bin" scan "$room" --frames 0:2 --swap-radius 1 --out "$d/bad" --no-progress
expect_contains "does not cover the depth range" "the error says why"
expect_rc 1 "a voxel size of zero" -- "$bin" scan "$room" --voxel 0 --out "$d/bad" --no-progress
expect_contains "--voxel" "the error names --voxel"
printf 'not a map' >"$d/junk.tmap"
expect_rc 1 "resuming from a file that is not a map" -- "$bin" scan "$room" --frames 0:2 --resume "$d/junk.tmap" --out "$d/bad" --no-progress
expect_contains "junk.tmap" "the error names the file"
expect_contains "TMAP" "and what is wrong with it"
finish
