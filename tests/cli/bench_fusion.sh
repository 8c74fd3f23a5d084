#!/usr/bin/env bash
# telemesh bench fusion --quick: the 7-Scenes case and the simulated room, whose records are scored
# against the room's exact surface: plausible figures, and the noisy room less accurate than the
# exact one. Skips, visibly, when the 7-Scenes data is absent.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
data=${TELEMESH_DATA:-$src/../shared/data}
[[ -d "$data/7scenes_redkitchen_tsdf500" ]] || { echo "skip 7scenes_redkitchen_tsdf500 not found: bench fusion not run"; finish; }
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT

expect_rc 0 "bench fusion --quick" -- "$bin" -q --threads 2 bench fusion --quick --data "$data" --json "$d/fusion.json"
python3 - "$d/fusion.json" <<'PY' && pass "room and 7-Scenes records with plausible values" || fail "bench fusion records"
import json, sys
j = json.load(open(sys.argv[1]))
r = {(x["case"], x["metric"]): x["value"] for x in j["results"] if x["system"] == "telemesh" and not x.get("variant")}
for case in ("7scenes_1cm", "room_1cm", "room-kinect-v1_1cm"):
    for m in ("ms_per_frame", "extract_ms", "triangles", "fscore_5mm", "fscore_1cm", "chamfer_mm", "accuracy_mm", "completeness_mm"):
        assert (case, m) in r, (case, m)
    assert r[(case, "ms_per_frame")] > 0 and r[(case, "triangles")] > 10000, case
# The exact room at 1 cm against its true surface.
assert r[("room_1cm", "fscore_1cm")] > 0.9, r[("room_1cm", "fscore_1cm")]
assert r[("room_1cm", "fscore_5mm")] > 0.6, r[("room_1cm", "fscore_5mm")]
assert r[("room_1cm", "accuracy_mm")] < 4, r[("room_1cm", "accuracy_mm")]
assert r[("room_1cm", "completeness_mm")] < 10, r[("room_1cm", "completeness_mm")]
# Kinect v1 noise costs accuracy, but the fused surface stays within a centimetre or so.
assert r[("room-kinect-v1_1cm", "fscore_1cm")] < r[("room_1cm", "fscore_1cm")]
assert r[("room-kinect-v1_1cm", "fscore_1cm")] > 0.5, r[("room-kinect-v1_1cm", "fscore_1cm")]
assert "room" in j["input"], j["input"]
PY
finish
