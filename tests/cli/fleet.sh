#!/usr/bin/env bash
# telemesh fleet: the whole fleet in one process (robots, workers, a SQLite map) with its outputs,
# the map exported again, and clear errors for bad input.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT

expect_rc 0 "two simulated robots, workers and the map in one process" -- "$bin" --threads 2 fleet run --robots 2 --source 'sim://terrain?camera_hz=5' --frames 15 --no-pace --out "$d/run" --no-progress
expect_contains "30 frames" "the log counts both robots' frames"
python3 - "$d/run" <<'PY' && pass "every scan segmented and merged, the map's nodes, files and traffic" || fail "fleet run outputs"
import json, os, sys
d = sys.argv[1]
s = json.load(open(os.path.join(d, "stats.json")))
assert [r["frames"] for r in s["robots"]] == [15, 15], s["robots"]
assert s["segment"]["scans"] == 30 and s["reconstruct"]["scans"] == 30, (s["segment"], s["reconstruct"])
assert s["reconstruct"]["ends"] == 2 and s["final_backlog"] == 0, s
assert s["segment"]["dead_letters"] == 0 and s["reconstruct"]["dead_letters"] == 0, s
assert s["nodes"] > 30 and s["reconstruct"]["views"] >= s["nodes"], s
assert all(0 < r["uplink_mb_per_s"] < 3 for r in s["robots"]), s["robots"]
for f in ("map.sqlite", "map.glb", "map.ply", "map_points.ply", "preview.png"):
    assert os.path.getsize(os.path.join(d, f)) > 200, f
frame = json.load(open(os.path.join(d, "map_frame.json")))
assert frame["origin"]["lat_deg"] > 0 and frame["nodes"] == s["nodes"], frame
PY
expect_rc 0 "telemesh info reads the map's GLB" -- "$bin" info "$d/run/map.glb"

# The western half of the map's nodes.
read -r x0 y0 x1 y1 < <(python3 -c "import json, sys; b = json.load(open(sys.argv[1]))['node_bounds']; print(b[0], b[1], (b[0] + b[2]) // 2, b[3])" "$d/run/map_frame.json")
expect_rc 0 "export a region of the map" -- "$bin" fleet export --store "$d/run/map.sqlite" --out "$d/region" --nodes "$x0" "$y0" "$x1" "$y1"
python3 - "$d" <<'PY' && pass "the region is a part of the map" || fail "fleet export region"
import json, os, sys
d = sys.argv[1]
whole = json.load(open(os.path.join(d, "run", "map_frame.json")))["nodes"]
part = json.load(open(os.path.join(d, "region", "map_frame.json")))["nodes"]
assert 0 < part < whole, (part, whole)
PY

expect_rc 1 "a robot count out of range is refused" -- "$bin" fleet run --robots 0 --out "$d/bad"
expect_contains "--robots: 0 is not 1-16" "and the error names the option and value"
expect_rc 1 "an unknown ground method is refused" -- "$bin" fleet run --robots 1 --frames 1 --method lowest --out "$d/bad"
expect_contains "'lowest' is not vertical-line or patch-planes" "and the error names it"
expect_rc 1 "a worker with an unknown role is refused" -- "$bin" fleet worker --role paint --redis redis://127.0.0.1:1
expect_contains "--role: 'paint'" "and the error names it"
expect_rc 1 "a store that is not a map is refused" -- "$bin" fleet export --store "$d/run/preview.png" --out "$d/bad"
expect_contains "preview.png" "and the error names the file"
expect_rc 2 "serving the map needs a store" -- "$bin" fleet map --serve
expect_contains "--store" "and the error names the option"
finish
