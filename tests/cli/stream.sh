#!/usr/bin/env bash
# telemesh serve / stream / receive over loopback: a relay, a viewer that writes GLBs, a sender from the simulated
# studio with audio; tokens refused; the status page; the demo's relay. Every process is bounded in time.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d)
trap 'stop_background; rm -rf "$d"' EXIT
port=$(free_port tcp)
url=ws://127.0.0.1:$port/room/cli

timeout 120 "$bin" serve --port "$port" --duration 100 --publish-token pub-secret --subscribe-token sub-secret \
  > "$d/serve.log" 2>&1 &
pids+=($!)
wait_for_log "$d/serve.log" "listening"
grep -q "listening" "$d/serve.log" && pass "serve listens" || { fail "serve did not start"; cat "$d/serve.log"; finish; }

# A viewer first, then the sender: 10 decoded frames written as GLB.
timeout 100 "$bin" receive --from "$url" --token sub-secret --frames 10 --out "$d/rx" --stats-json "$d/rx.json" \
  --idle-timeout 30 > "$d/receive.log" 2>&1 &
rx=$!
pids+=($rx)
sleep 1
expect_rc 0 "stream 30 studio frame sets with audio" -- timeout 100 "$bin" stream \
  --source "sim://studio?rig=front-back&color=registered" --to "$url" --token pub-secret --frames 30 \
  --tiers medium,minimal --audio tone:440
expect_contains "frame sets in" "stream reports its frames, bitrate and frame time"
wait "$rx"; rc=$?
[[ $rc == 0 ]] && pass "receive got its 10 frames and ended (exit 0)" || { fail "receive exit $rc"; tail -5 "$d/receive.log"; }
python3 - "$d/rx.json" "$d/rx" <<'PY' && pass "received frames decoded, written as GLB, latency measured" || fail "received frames wrong"
import glob, json, sys
j = json.load(open(sys.argv[1]))
assert j["frames"] == 10, j
assert 0 < j["latency_ms_median"] < 1000, j
files = sorted(glob.glob(sys.argv[2] + "/*.glb"))
assert len(files) == 10, files
# The audio track: packets arrived, their stamps rise, each mesh frame has audio within a frame (33 ms).
assert j["audio_packets"] > 5 and j["audio_monotonic"] and j["audio_to_mesh_max_ms"] <= 33.4, j
for f in files:
    b = open(f, "rb").read()
    assert b[:4] == b"glTF" and len(b) > 20000, (f, len(b))
PY
grep -q "pub-secret\|sub-secret" "$d"/*.log && fail "a token appears in a log" || pass "no token in any log"

expect_rc 1 "stream with a wrong publish token fails" -- timeout 30 "$bin" stream --source "sim://studio" \
  --to "$url" --token wrong --frames 1
expect_contains "auth" "and says the token was refused"
expect_rc 1 "receive with a wrong subscribe token fails" -- timeout 30 "$bin" receive --from "$url" --token nope \
  --frames 1
expect_contains "auth" "and says the token was refused"

expect_rc 1 "a malformed --room-pose is refused" -- "$bin" stream --to "$url" --room-pose 1,2,x,0 --frames 1
expect_contains "--room-pose: '1,2,x,0' is not X,Y,Z,YAW" "and the error names the flag and value"

python3 - "$port" <<'PY' && pass "the status page is JSON with the room" || fail "status page wrong"
import json, sys, urllib.request
doc = json.load(urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/status", timeout=5))
assert "rooms" in doc, doc
PY

# The demo runs its own relay on any free port and prints where to watch.
expect_rc 0 "demo --frames 5 --port 0" -- timeout 120 "$bin" demo --frames 5 --port 0 --tiers minimal
expect_contains "receive --from ws://127.0.0.1:" "demo prints how to watch its room"
if [[ -f $src/web/dist/index.html ]]; then
  expect_contains "viewer: http://127.0.0.1:" "and, with the web viewer built, the viewer's address"
fi
expect_contains "median frame" "demo reports its frame time"
finish
