#!/usr/bin/env bash
# telemesh record / replay: a real sequence and the simulator into rig folders (PNG and zstd depth, ground truth
# kept), replay as fast as possible and in real time, and --skip-bad on a long run with bad frames.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
data=${TELEMESH_DATA:-$src/../shared/data}
seven=$data/7scenes_redkitchen_tsdf500
# The JSON document in LAST_OUTPUT (stderr's log lines come before it).
js() { sed -n '/^{/,$p' <<<"$LAST_OUTPUT"; }
py() { js | python3 -c "import json,sys; j=json.load(sys.stdin); sys.exit(0 if ($1) else 1)"; }
check() { if py "$1"; then pass "$2"; else fail "$2: $(head -c 600 <<<"$LAST_OUTPUT")"; fi; }

expect_rc 2 "record without --out is a usage error" -- "$bin" record "$d"
expect_rc 2 "record --depth tiff is a usage error" -- "$bin" record "$d" --out "$d/x" --depth tiff
expect_rc 1 "record of a folder that is no source fails" -- "$bin" record "$d/nothing" --out "$d/x"
expect_contains "nothing: no such file or folder" "and names it"

# The simulator (a live source) into a rig folder with PNG depth and colour; replay reads the same count back.
expect_rc 0 "record sim://studio --frames 4" -- "$bin" record "sim://studio?rig=front-back&seed=3" --out "$d/sim" \
  --frames 4 --color png --json
check "j['frame_sets'] == 4 and j['frames'] == 8 and j['bytes'] > 100000 and j['bad_frames'] == []" \
  "4 frame sets of 2 cameras recorded, bytes counted"
expect_rc 0 "replay the simulator recording" -- "$bin" replay "$d/sim" --json
check "j['frame_sets'] == 4 and j['frames'] == 8 and abs(j['recorded_rate_hz'] - 30) < 1" \
  "replay yields the 4 sets at the simulator's 30 Hz"
expect_rc 0 "info on the simulator recording" -- "$bin" info "$d/sim" --json --depth-frames 0
check "j['format'] == 'rig-folder' and j['has_ground_truth'] and j['frames_with_ground_truth'] == 4" \
  "the simulator's ground-truth poses are kept (groundtruth.txt)"

mkv=$data/azure_kinect_1frame_pyk4a/recording.mkv
if [[ -f "$mkv" ]] && "$bin" --version | grep -q azure-kinect-mkv; then
  expect_rc 0 "record the Azure Kinect .mkv" -- "$bin" record "$mkv" --out "$d/mkv" --depth zstd --json
  check "j['frame_sets'] == 1 and j['bad_frames'] == []" "its one capture is recorded"
  expect_rc 0 "info on the .mkv recording" -- "$bin" info "$d/mkv" --json --depth-frames 1
  # SOURCE.md: depth 165-3690 mm, 76 % valid; colour 1280 x 720.
  check "abs(j['depth_range']['min_m'] - 0.165) < 1e-9 and abs(j['depth_range']['max_m'] - 3.69) < 1e-9 and j['sensors'][0]['color']['width'] == 1280" \
    "the recording keeps the capture's depth and the colour size"
else
  echo "skip .mkv recording: no sample or no FFmpeg in this build"
fi

if [[ -d "$seven" ]]; then
  expect_rc 0 "record 7-Scenes, 30 frames, zstd depth" -- "$bin" record "$seven" --out "$d/zst" --frames 30 --depth zstd --json
  check "j['frame_sets'] == 30 and j['depth_format'] == 'zstd' and j['mb_per_s'] > 0" "30 frames recorded with MB/s"
  zst_bytes=$(js | python3 -c "import json,sys; print(json.load(sys.stdin)['bytes'])")
  [[ -n $(find "$d/zst" -name '000029.depth.zst') ]] && pass "depth files are .depth.zst" || fail "no .depth.zst files"
  [[ $(grep -vc '^#' "$d/zst/groundtruth.txt") == 30 ]] && pass "groundtruth.txt has the 30 poses" \
    || fail "groundtruth.txt: $(wc -l < "$d/zst/groundtruth.txt") lines"
  expect_rc 0 "record the same frames with PNG depth" -- "$bin" record "$seven" --out "$d/png" --frames 30 --json
  png_bytes=$(js | python3 -c "import json,sys; print(json.load(sys.stdin)['bytes'])")
  # Same colour JPEGs in both, so the difference is the depth codec.
  ((zst_bytes < png_bytes)) && pass "zstd recording is smaller ($zst_bytes < $png_bytes bytes)" \
    || fail "zstd $zst_bytes >= png $png_bytes bytes"
  expect_rc 0 "info on the zstd recording" -- "$bin" info "$d/zst" --json --depth-frames 5
  zst_info=$(js)
  expect_rc 0 "info on 7-Scenes" -- "$bin" info "$seven" --json --depth-frames 0
  expect_rc 0 "info on the PNG recording" -- "$bin" info "$d/png" --json --depth-frames 5
  python3 - "$zst_info" "$(js)" <<'PY' && pass "zstd and PNG recordings have the same depth statistics and poses" || fail "recordings differ"
import json, sys
a, b = json.loads(sys.argv[1]), json.loads(sys.argv[2])
assert a['depth_range'] == b['depth_range'], (a['depth_range'], b['depth_range'])
assert a['frames'] == b['frames'] == 30 and a['frames_with_ground_truth'] == 30
assert a['intrinsics'] == b['intrinsics']
PY
  expect_rc 0 "replay as fast as possible" -- "$bin" replay "$d/zst" --json
  check "j['frame_sets'] == 30 and j['frame_sets_per_s'] > 5 and 'lateness_ms' not in j" "replay reports frames/s"
  # 7-Scenes has no timestamps: 30 Hz is assumed. At half speed 14 intervals take 0.93 s, and each set (zstd depth
  # and a JPEG) decodes well within its 67 ms even on a busy 2-core machine.
  expect_rc 0 "replay --realtime --speed 0.5 --frames 15" -- "$bin" replay "$d/zst" --realtime --speed 0.5 --frames 15 --json
  check "j['frame_sets'] == 15 and 0.9 < j['seconds'] < 3 and j['lateness_ms']['median'] < 40" \
    "real-time replay keeps the recorded rate (x0.5) with small lateness"
  expect_rc 0 "replay --frames 7" -- "$bin" replay "$d/zst" --frames 7
  expect_contains "replayed 7 frame set(s)" "--frames stops the replay"
  grep -q lateness <<<"$LAST_OUTPUT" && fail "lateness reported without --realtime" || pass "no lateness without --realtime"

  # --skip-bad on a long run: 60 frames, three of them corrupt.
  expect_rc 0 "record 60 frames" -- "$bin" record "$seven" --out "$d/long" --frames 60 --depth zstd -q
  for i in 000007 000031 000032; do
    f=$(find "$d/long" -name "$i.depth.zst"); head -c 100 "$f" > "$f.tmp" && mv "$f.tmp" "$f"
  done
  expect_rc 1 "replay stops at the first bad frame" -- "$bin" replay "$d/long"
  expect_contains "000007.depth.zst" "and names its file"
  expect_rc 0 "replay --skip-bad carries on" -- "$bin" replay "$d/long" --skip-bad --json
  check "j['frame_sets'] == 57 and [b['position'] for b in j['bad_frames']] == [7, 31, 32] and '000031.depth.zst' in j['bad_frames'][1]['error']" \
    "replay --skip-bad reports the 3 bad frames by position and file and reads the other 57"
  expect_rc 0 "record --skip-bad of the damaged recording" -- "$bin" record "$d/long" --out "$d/again" --skip-bad
  expect_contains "recorded 57 frame set(s)" "record --skip-bad writes the 57 good frames"
  expect_contains "3 bad frame(s)" "and counts the bad ones"
  expect_contains "bad frame at position 31" "and lists them"
else
  echo "skip 7scenes_redkitchen_tsdf500 not found: the real-sequence checks did not run"
fi
finish
