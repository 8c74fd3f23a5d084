#!/usr/bin/env bash
# The fleet as separate processes on a real redis-server (127.0.0.1, a free port, AOF with
# appendfsync always, started and stopped here): a robot, a segmentation worker and reconstruction
# workers. Faults: kill -9 of a reconstruction worker mid-stream (its pending scans are claimed by
# another), redis-server killed and restarted (no acknowledged scan lost), a malformed message (dead
# letter with its reason, the workers carry on), a robot that reconnects (its stream resumes).
# Every scan must be in the map exactly once. Exit 77 (skipped) without redis-server.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
[[ -x /usr/bin/redis-server && -x /usr/bin/redis-cli ]] || { echo "skipped: redis-server is not installed"; exit 77; }
d=$(mktemp -d)
port=$(free_port)
url="redis://127.0.0.1:$port"
redis_pid=
start_redis() {
  /usr/bin/redis-server --bind 127.0.0.1 --port "$port" --dir "$d" --save '' --appendonly yes \
    --appendfsync always --daemonize no > "$d/redis.log" 2>&1 &
  redis_pid=$!
  for _ in $(seq 50); do redis-cli -p "$port" ping 2>/dev/null | grep -q PONG && return 0; sleep 0.1; done
  return 1
}
cleanup() { stop_background; [[ -n $redis_pid ]] && kill -9 "$redis_pid" 2>/dev/null; rm -rf "$d"; }
trap cleanup EXIT
rcli() { redis-cli -p "$port" "$@"; }
start_redis || { fail "redis-server did not start"; finish; }

robot=(timeout 120 "$bin" --threads 1 fleet robot --source 'sim://terrain?robot=0&camera_hz=5' --redis "$url" --no-pace)
worker() {  # worker ROLE NAME: a worker in the background that stops 8 s after its last work
  timeout 150 "$bin" --threads 1 fleet worker --role "$1" --consumer "$2" --redis "$url" --claim-ms 1500 --idle-exit 8 > "$d/$2.log" 2>&1 &
  pids+=($!)
}

# A robot's first 12 frames, then it disconnects; a segmentation worker and reconstruction worker A.
expect_rc 0 "robot 0 publishes 12 frames" -- "${robot[@]}" --frames 12
worker segment seg
worker reconstruct A
a_pid=${pids[-1]}
# A takes scans; kill -9 it while it holds some (pending, not acknowledged).
for _ in $(seq 100); do
  n=$(rcli XINFO GROUPS fleet:segmented:0 2>/dev/null | awk 'f {print; exit} /^pending$/ {f=1}')
  [[ -n $n && $n -gt 0 ]] && break
  sleep 0.1
done
# (the worker is the child of `timeout`)
pkill -9 -P "$a_pid" 2>/dev/null; kill -9 "$a_pid" 2>/dev/null
pass "reconstruction worker A killed with scans pending (${n:-?})"

# redis-server killed and restarted on the same AOF while the robot reconnects and continues.
kill -9 "$redis_pid"; wait "$redis_pid" 2>/dev/null
start_redis && pass "redis-server restarted from its append-only file" || fail "redis-server restart"
expect_rc 0 "robot 0 reconnects and sends 12 more frames" -- "${robot[@]}" --frames 12
# A malformed message in the robot's ingest stream.
rcli XADD fleet:ingest:0 '*' p 'not an uplink message' > /dev/null
worker reconstruct B
for p in "${pids[@]}"; do wait "$p" 2>/dev/null; done
pids=()

python3 - "$d" <<'PY' && pass "worker B claimed the killed worker's scans" || fail "claim after kill -9"
import re, sys
log = open(sys.argv[1] + "/B.log").read()
m = re.search(r"(\d+) claimed", log)
assert m and int(m.group(1)) > 0, log[-400:]
PY
dead=$(rcli XLEN fleet:ingest:0:dead)
reason=$(rcli XREVRANGE fleet:ingest:0:dead + - COUNT 1 | grep -A1 '^reason$' | tail -1)
[[ $dead == 1 && $reason == *uplink* ]] && pass "the malformed message is a dead letter with its reason ($reason)" || fail "dead letter: $dead entries, reason '$reason'"
for s in fleet:ingest:0 fleet:segmented:0; do
  g=$([[ $s == *ingest* ]] && echo segment || echo reconstruct)
  info=$(rcli XINFO GROUPS "$s" | tr '\n' ' ')
  [[ $info == *"pending 0 "* ]] && pass "$g group: nothing left pending" || fail "$g group on $s: $info"
done
[[ $(rcli HGET tm:meta robot:0:next_seq) == 24 ]] && pass "the reconnected robot continued its sequence at 12 (24 scans)" || fail "next_seq $(rcli HGET tm:meta robot:0:next_seq)"

# Exactly once: every scan 0..23 is applied to some node, and each node's version counts distinct
# scan ids (one version per applied id: none counted twice).
python3 - "$port" <<'PY' && pass "every one of the 24 scans is in the map, none twice" || fail "exactly once"
import subprocess, sys
port = sys.argv[1]
def r(*a):
    return subprocess.run(["redis-cli", "-p", port, *a], capture_output=True, text=True, check=True).stdout.split("\n")
seen = set()
nodes = [k for k in r("--scan", "--pattern", "tm:node:*") if k]
assert len(nodes) > 20, len(nodes)
for k in nodes:
    name = k[len("tm:node:"):]
    version = int(r("HGET", k, "version")[0])
    ids = [s for s in r("ZRANGE", f"tm:applied:{name}:0", "0", "-1") if s]
    # The views refreshed at the robot's ends are updates of robot 0 with the top bit set.
    ends = [s for s in r("ZRANGE", f"tm:applied:{name}:{0x80000000}", "0", "-1") if s]
    assert version == len(ids) + len(ends), (name, version, ids, ends)
    seen.update(int(s) for s in ids)
missing = set(range(24)) - seen
assert not missing, sorted(missing)
PY
finish
