#!/usr/bin/env bash
# telemesh calibrate on a simulated miscalibrated rig (both cameras off by 5 deg / 5 cm): the
# rotation of camera 1 relative to camera 0 gets at least twice closer to the simulator's true rig
# and the translation no worse, residuals fall, the JSON report agrees with the files, and bad input
# fails with a message. (ICP on the scene does not reach the issue's 0.5 deg / 5 mm on this rig: its
# two views share almost only the floor; docs/calibration.md.) Then --target ball, which does.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT

expect_rc 0 "simulate a front-back kinect-v2 rig off by 5 deg / 5 cm" -- \
  "$bin" simulate studio --frames 1 --color none --perturb-rot-deg 5 --perturb-trans-m 0.05 \
  --no-gt-images --gt-mesh-every 0 --no-progress --out "$d/rig"
expect_rc 0 "calibrate writes a refined rig" -- \
  "$bin" calibrate "$d/rig" --out "$d/refined.json" --truth "$d/rig/gt/rig.json" --json "$d/report.json"
# Relative pose error of camera 1 against camera 0: rig files BELIEVED, REFINED, TRUTH ->
# "before_deg before_m after_deg after_m".
cat > "$d/relerr.py" <<'PY'
import json, math, sys
def rig(path):
    return {s["name"]: s for s in json.load(open(path))["sensors"]}
def T(s):
    m = s["T_rig_depth"]
    return [m[0:4], m[4:8], m[8:12]] if isinstance(m[0], (int, float)) else m
def rel(r):
    names = sorted(r)
    a, b = T(r[names[0]]), T(r[names[1]])
    Ra = [row[:3] for row in a]; ta = [row[3] for row in a]
    Rb = [row[:3] for row in b]; tb = [row[3] for row in b]
    R = [[sum(Ra[k][i] * Rb[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    t = [sum(Ra[k][i] * (tb[k] - ta[k]) for k in range(3)) for i in range(3)]
    return R, t
def err(x, y):
    (R1, t1), (R2, t2) = x, y
    tr = sum(R1[k][i] * R2[k][i] for i in range(3) for k in range(3))
    ang = math.degrees(math.acos(max(-1.0, min(1.0, (tr - 1) / 2))))
    return ang, math.dist(t1, t2)
truth = rel(rig(sys.argv[3]))
print(*err(rel(rig(sys.argv[1])), truth), *err(rel(rig(sys.argv[2])), truth))
PY
python3 - "$d" <<'PY' && pass "refined rig closer to the truth, residuals fall" || fail "calibration accuracy (see above)"
import json, subprocess, sys
d = sys.argv[1]
e = [float(x) for x in subprocess.check_output(
    ["python3", f"{d}/relerr.py", f"{d}/rig/rig.json", f"{d}/refined.json", f"{d}/rig/gt/rig.json"]).split()]
before, after = e[0:2], e[2:4]
rep = json.load(open(f"{d}/report.json"))
cam = rep["cameras"][1]
print(f"before {before[0]:.3f} deg {1000*before[1]:.1f} mm, after {after[0]:.3f} deg {1000*after[1]:.2f} mm, "
      f"rounds {rep['rounds']}, report after {cam['truth_error_after']}")
ok = before[0] > 2 and after[0] < before[0] / 2 and after[1] <= before[1]
ok = ok and cam["after"]["rms_mm"] < cam["before"]["rms_mm"] and rep["converged"]
ok = ok and abs(cam["truth_error_after"]["rot_deg"] - after[0]) < 1e-3
sys.exit(0 if ok else 1)
PY
expect_rc 0 "text report" -- "$bin" calibrate "$d/rig" --max-rounds 2 --truth "$d/rig/gt/rig.json"
expect_contains "residual" "text report names the residuals"
expect_contains "against --truth" "text report compares with the truth"
expect_rc 1 "a reference camera the rig lacks fails" -- "$bin" calibrate "$d/rig" --reference 5
expect_contains "--reference 5" "and names the option and value"
expect_rc 1 "a missing input fails" -- "$bin" calibrate "$d/none"
expect_rc 2 "an unknown method is a usage error" -- "$bin" calibrate "$d/rig" --method magic

# --target ball: a 10 cm ball carried through the empty studio, both cameras off by 5 deg / 5 cm.
# The issue's acceptance: camera 1 within 0.5 deg / 5 mm of the truth relative to camera 0.
expect_rc 0 "simulate a ball capture (rig off by 5 deg / 5 cm)" -- \
  "$bin" simulate studio --people 0 --ball-radius 0.1 --frames 60 --color none --perturb-rot-deg 5 \
  --perturb-trans-m 0.05 --no-gt-images --gt-mesh-every 0 --no-progress --out "$d/ball"
expect_rc 0 "calibrate --target ball writes a solved rig" -- \
  "$bin" calibrate "$d/ball" --target ball --ball-radius 0.1 --out "$d/ball.json" \
  --truth "$d/ball/gt/rig.json" --json "$d/ball-report.json"
python3 - "$d" <<'PY' && pass "ball: within 0.5 deg / 5 mm, report agrees" || fail "ball calibration accuracy (see above)"
import json, subprocess, sys
d = sys.argv[1]
e = [float(x) for x in subprocess.check_output(
    ["python3", f"{d}/relerr.py", f"{d}/ball/rig.json", f"{d}/ball.json", f"{d}/ball/gt/rig.json"]).split()]
rep = json.load(open(f"{d}/ball-report.json"))
cam = rep["cameras"][1]
print(f"ball: before {e[0]:.3f} deg {1000*e[1]:.1f} mm, after {e[2]:.4f} deg {1000*e[3]:.2f} mm, "
      f"{rep['ball_positions']} positions, centres {cam['centre_rms_before_mm']:.1f} -> {cam['centre_rms_after_mm']:.2f} mm")
ok = e[0] > 2 and e[2] < 0.5 and e[3] < 0.005 and rep["ball_positions"] >= 50
ok = ok and cam["centre_rms_after_mm"] < cam["centre_rms_before_mm"] / 10
ok = ok and abs(cam["truth_error_after"]["trans_mm"] - 1000 * e[3]) < 1e-3
sys.exit(0 if ok else 1)
PY
expect_rc 0 "ball: text report" -- "$bin" calibrate "$d/ball" --target ball --frames 30
expect_contains "ball found" "names what each camera found"
expect_rc 1 "a capture without the ball fails" -- "$bin" calibrate "$d/rig" --target ball
expect_contains "camera 1 (cam1)" "and names the camera"
expect_rc 2 "an implausible ball radius is a usage error" -- "$bin" calibrate "$d/ball" --target ball --ball-radius 3
finish
