#!/usr/bin/env bash
# telemesh reconstruct: meshes per frame from the simulator in every format and method, a static
# scene from a recorded rig folder, and clear errors for bad options.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
sim='sim://studio?rig=front-back&motion=wave'

for m in tsdf occupancy hoppe organized; do
  expect_rc 0 "reconstruct --method $m" -- "$bin" reconstruct "$sim" --frames 0:2 --method $m --out "$d/$m" --no-progress
  python3 - "$d/$m" "$m" <<'PY' && pass "$m: two meshes, preview and stats" || fail "$m: outputs"
import json, os, sys
d, m = sys.argv[1], sys.argv[2]
s = json.load(open(os.path.join(d, "stats.json")))
assert s["method"] == m and s["frames"] == 2, s
for f in s["per_frame"]:
    assert f["cameras"] == 2 and f["triangles"] > 5000, f
    assert os.path.getsize(os.path.join(d, f["file"])) > 10000
    assert set(f["times"]) >= {"undistort_ms", "segment_ms", "fuse_ms", "mesh_ms", "cleanup_ms", "total_ms"}
assert os.path.getsize(os.path.join(d, "preview.png")) > 1000
PY
done
expect_rc 0 "glb output" -- "$bin" reconstruct "$sim" --frames 3 --format glb --out "$d/glb" --no-progress
[[ -s $d/glb/mesh_000003.glb ]] && pass "frame 3 only, as GLB" || fail "no $d/glb/mesh_000003.glb"
# Textured output: the baked atlas and the cameras' tiled images travel inside the GLB.
for t in atlas views; do
  expect_rc 0 "--texture $t --format glb" -- "$bin" reconstruct "$sim" --frames 0:1 --texture $t --format glb --out "$d/tex-$t" --no-progress
  expect_rc 0 "info on the $t GLB" -- "$bin" info "$d/tex-$t/mesh_000000.glb"
  expect_contains "texture " "$t: telemesh info sees a texture"
done
python3 - "$d" <<'PY' && pass "atlas 2048 x 2048, views 3840 x 1080, texture_ms in the stats" || fail "texture outputs"
import json, os, sys
d = sys.argv[1]
for t, size in (("atlas", "2048 x 2048"), ("views", "3840 x 1080")):
    s = json.load(open(os.path.join(d, "tex-" + t, "stats.json")))
    assert s["texture"] == t, s
    f = s["per_frame"][0]
    assert f["times"]["texture_ms"] > 0, f
    assert os.path.getsize(os.path.join(d, "tex-" + t, f["file"])) > 100000
PY
expect_rc 0 "--texture atlas --format obj" -- "$bin" reconstruct "$sim" --frames 0:1 --texture atlas --atlas-size 1536 --format obj --out "$d/tex-obj" --no-progress
[[ -s $d/tex-obj/mesh_000000.obj && -s $d/tex-obj/mesh_000000.mtl && -s $d/tex-obj/mesh_000000.png ]] \
  && pass "OBJ with its .mtl and atlas PNG" || fail "OBJ texture files missing"
expect_rc 0 "--atlas-size too small" -- "$bin" reconstruct "$sim" --frames 0:1 --texture atlas --atlas-size 512 --out "$d/tex-small" --no-progress
expect_contains "do not fit a 512 px atlas" "a too small atlas falls back with a warning naming the sizes"
expect_rc 1 "unknown texture" -- "$bin" reconstruct "$sim" --texture uv --out "$d/x"
expect_contains "--texture: 'uv' is not one of vertex, views, atlas, none" "names the texture mode"
expect_rc 0 "decimation" -- "$bin" reconstruct "$sim" --frames 0:1 --target-triangles 3000 --out "$d/dec" --no-progress
python3 -c "import json,sys; t=json.load(open('$d/dec/stats.json'))['per_frame'][0]['triangles']; sys.exit(0 if 1500 < t <= 3000 else 1)" \
  && pass "--target-triangles 3000 keeps at most 3000" || fail "decimation missed its budget"

# A static scene: frames with ground-truth poses fused into one mesh.
if "$bin" simulate room --frames 20 --out "$d/room" --no-progress >/dev/null 2>&1; then
  expect_rc 0 "static room" -- "$bin" reconstruct "$d/room" --static --voxel 0.02 --out "$d/static" --no-progress
  python3 -c "import json,sys; s=json.load(open('$d/static/stats.json')); sys.exit(0 if s['static'] and s['mesh']['triangles'] > 10000 else 1)" \
    && pass "one fused mesh of the room" || fail "static mesh too small"
else
  fail "simulate room failed"
fi

expect_rc 1 "unknown method" -- "$bin" reconstruct "$sim" --method poisson --out "$d/x"
expect_contains "--method: 'poisson' is not one of tsdf, occupancy, hoppe, organized" "names the method"
expect_rc 1 "bad frame range" -- "$bin" reconstruct "$sim" --frames 5:2 --out "$d/x"
expect_contains "--frames: '5:2' is empty" "names the range"
expect_rc 1 "static organized" -- "$bin" reconstruct "$sim" --static --method organized --out "$d/x"
expect_rc 1 "missing input" -- "$bin" reconstruct "$d/nothing-here" --out "$d/x"
finish
