#!/usr/bin/env bash
# telemesh serve --udp-port / receive --udp over loopback: the viewer takes its mesh frames over UDP (the status page
# says so) and decodes them. Every process is bounded in time.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d)
trap 'stop_background; rm -rf "$d"' EXIT
port=$(free_port tcp)
udp_port=$(free_port udp)
url=tcp://127.0.0.1:$port/room/udp

timeout 120 "$bin" serve --port "$port" --udp-port "$udp_port" --duration 100 > "$d/serve.log" 2>&1 &
pids+=($!)
wait_for_log "$d/serve.log" "listening"
grep -q "over UDP for viewers that ask: 127.0.0.1:$udp_port" "$d/serve.log" && pass "serve offers UDP on its port" \
  || { fail "serve did not start with UDP"; cat "$d/serve.log"; finish; }

timeout 100 "$bin" receive --udp --from "$url" --frames 10 --stats-json "$d/rx.json" --idle-timeout 30 \
  > "$d/receive.log" 2>&1 &
rx=$!
pids+=($rx)
python3 - "$port" <<'PY' && pass "the status page shows the viewer on UDP" || fail "viewer not on UDP"
import json, sys, time, urllib.request
for _ in range(50):
    doc = json.load(urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/status", timeout=5))
    viewers = [v for r in doc["rooms"] for v in r["viewers"]]
    if viewers and viewers[0]["udp"]:
        sys.exit(0)
    time.sleep(0.1)
sys.exit(1)
PY
expect_rc 0 "stream 30 studio frame sets" -- timeout 100 "$bin" stream --source "sim://studio?rig=front-back" \
  --to "$url" --frames 30
wait "$rx"; rc=$?
[[ $rc == 0 ]] && pass "receive --udp got its 10 frames (exit 0)" || { fail "receive exit $rc"; tail -5 "$d/receive.log"; }
python3 - "$d/rx.json" <<'PY' && pass "frames over UDP decoded" || fail "received frames wrong"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["frames"] == 10, j
PY
finish
