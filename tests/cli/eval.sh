#!/usr/bin/env bash
# telemesh eval mesh / trajectory on files written here: known offsets give known metrics.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT

python3 - "$d" <<'PY'
import math, sys
d = sys.argv[1]
def plane(path, z):
    n = 20
    with open(path, "w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {(n+1)**2}\nproperty float x\nproperty float y\nproperty float z\n")
        f.write(f"element face {2*n*n}\nproperty list uchar int vertex_indices\nend_header\n")
        for y in range(n + 1):
            for x in range(n + 1):
                f.write(f"{x/n} {y/n} {z}\n")
        for y in range(n):
            for x in range(n):
                a = y * (n + 1) + x
                f.write(f"3 {a} {a+1} {a+n+2}\n3 {a} {a+n+2} {a+n+1}\n")
plane(f"{d}/a.ply", 0.0)
plane(f"{d}/b.ply", 0.007)
# A circle trajectory and a copy moved by a rigid offset (rotation about z by 0.5 rad, shift (1, 2, 3)).
c, s = math.cos(0.5), math.sin(0.5)
with open(f"{d}/ref.txt", "w") as r, open(f"{d}/est.txt", "w") as e:
    for i in range(200):
        t, a = i / 30, 0.05 * i
        x, y, z = math.cos(a), math.sin(a), 0.1 * a
        r.write(f"{t:.6f} {x} {y} {z} 0 0 0 1\n")
        qz, qw = math.sin(0.25), math.cos(0.25)
        e.write(f"{t:.6f} {c*x - s*y + 1} {s*x + c*y + 2} {z + 3} 0 0 {qz} {qw}\n")
PY

json() { python3 -c "import json,sys; print(json.load(sys.stdin)['$1'])"; }
expect_rc 0 "eval mesh of a mesh against itself" -- "$bin" eval mesh "$d/a.ply" "$d/a.ply" --json - --samples 20000
python3 -c "import json,sys; sys.exit(json.load(sys.stdin)['chamfer_mm'] > 1e-4)" <<<"$LAST_OUTPUT" \
  && pass "self Chamfer is 0 (to float precision)" || fail "self Chamfer: $(json chamfer_mm <<<"$LAST_OUTPUT")"
expect_rc 0 "eval mesh of planes 7 mm apart at 5 mm" -- "$bin" eval mesh "$d/a.ply" "$d/b.ply" --threshold 0.005 --json - --samples 20000
[[ $(json fscore <<<"$LAST_OUTPUT") == 0.0 ]] && pass "F@5mm is 0" || fail "F@5mm: $(json fscore <<<"$LAST_OUTPUT")"
python3 -c "import json,sys; v=json.load(sys.stdin)['accuracy_mm']; sys.exit(abs(v-7)>1e-3)" <<<"$LAST_OUTPUT" \
  && pass "accuracy is 7 mm" || fail "accuracy is not 7 mm"
expect_rc 0 "and at 1 cm" -- "$bin" eval mesh "$d/a.ply" "$d/b.ply" --json - --samples 20000
[[ $(json fscore <<<"$LAST_OUTPUT") == 1.0 ]] && pass "F@1cm is 1" || fail "F@1cm: $(json fscore <<<"$LAST_OUTPUT")"
expect_rc 1 "a missing mesh fails" -- "$bin" eval mesh "$d/nope.ply" "$d/a.ply"
expect_contains "nope.ply" "and the error names the file"

expect_rc 0 "eval trajectory of a rigidly moved copy" -- "$bin" eval trajectory "$d/est.txt" "$d/ref.txt" --json -
python3 -c "import json,sys; j=json.load(sys.stdin); sys.exit(not (j['ate_rmse_m'] < 1e-6 and j['rpe_trans_m'] < 1e-6 and j['matched'] == 200))" <<<"$LAST_OUTPUT" \
  && pass "ATE and RPE are 0 after alignment" || fail "ATE/RPE not 0: $LAST_OUTPUT"
expect_rc 0 "without alignment" -- "$bin" eval trajectory "$d/est.txt" "$d/ref.txt" --align none --json -
python3 -c "import json,sys; sys.exit(json.load(sys.stdin)['ate_rmse_m'] < 1)" <<<"$LAST_OUTPUT" \
  && pass "the offset shows" || fail "ATE without alignment too small"
printf '0.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0\n' > "$d/bad.txt"
expect_rc 1 "a malformed trajectory fails" -- "$bin" eval trajectory "$d/bad.txt" "$d/ref.txt"
expect_contains "bad.txt" "and the error names the file"
finish
