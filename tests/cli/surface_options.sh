#!/usr/bin/env bash
# telemesh reconstruct's surface options: Hoppe's k-nearest-neighbour normals (both orientations),
# stitching the organized method's front/back gap (and turning it off), and clear errors for bad
# values.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
sim='sim://studio?rig=front-back&motion=wave'

for n in grid knn-tree knn-sensor; do
  expect_rc 0 "hoppe --hoppe-normals $n" -- "$bin" reconstruct "$sim" --frames 0:1 --method hoppe --hoppe-normals $n --out "$d/$n" --no-progress
  python3 -c "import json,sys; f=json.load(open('$d/$n/stats.json'))['per_frame'][0]; sys.exit(0 if f['triangles'] > 5000 and not f['warnings'] else 1)" \
    && pass "$n: a mesh without warnings" || fail "$n: no mesh or warnings"
done

for s in stitch no-stitch; do
  flag=(); [[ $s == no-stitch ]] && flag=(--no-stitch)
  expect_rc 0 "organized $s" -- "$bin" reconstruct "$sim" --frames 0:1 --method organized --min-component 0 "${flag[@]}" --out "$d/$s" --no-progress
done
python3 - "$d" <<'PY' && pass "stitching adds bridge triangles and no vertices" || fail "stitching changed nothing"
import json, sys
a = json.load(open(sys.argv[1] + "/stitch/stats.json"))["per_frame"][0]
b = json.load(open(sys.argv[1] + "/no-stitch/stats.json"))["per_frame"][0]
assert a["vertices"] == b["vertices"], (a["vertices"], b["vertices"])
assert a["triangles"] > b["triangles"] + 200, (a["triangles"], b["triangles"])
PY

expect_rc 1 "unknown hoppe normals" -- "$bin" reconstruct "$sim" --method hoppe --hoppe-normals pca --out "$d/x"
expect_contains "--hoppe-normals: 'pca' is not one of grid, knn-tree, knn-sensor" "names the choices"
expect_rc 2 "knn out of range" -- "$bin" reconstruct "$sim" --method hoppe --knn 2 --out "$d/x"
expect_contains "--knn: Value 2 not in range 3 to 64" "names --knn and its range"
finish
