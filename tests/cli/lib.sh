# Helpers for the CLI tests: each check prints one line; the script exits non-zero if any failed.
failures=0
pass() { echo "ok   $*"; }
fail() { echo "FAIL $*"; failures=$((failures + 1)); }
# expect_rc CODE DESCRIPTION -- COMMAND...
expect_rc() {
  local want=$1 what=$2; shift 3
  local out rc
  out=$("$@" 2>&1); rc=$?
  if [[ $rc == "$want" ]]; then pass "$what (exit $rc)"; else fail "$what: exit $rc, expected $want"; echo "$out" | tail -5; fi
  LAST_OUTPUT=$out
}
# expect_contains TEXT DESCRIPTION  (searches LAST_OUTPUT)
expect_contains() {
  if grep -qF -- "$1" <<<"$LAST_OUTPUT"; then pass "$2"; else fail "$2: output lacks '$1'"; fi
}
# free_port [tcp|udp]: a port on 127.0.0.1 nothing listens on now.
free_port() {
  python3 -c "import socket, sys; s = socket.socket(type=socket.SOCK_DGRAM if sys.argv[1] == 'udp' else socket.SOCK_STREAM); s.bind(('127.0.0.1', 0)); print(s.getsockname()[1])" "${1:-tcp}"
}
# Background processes a test starts (pids+=($!)); stop_background kills them (call it from the EXIT trap).
pids=()
stop_background() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done; }
# wait_for_log FILE TEXT: up to 10 s for TEXT to appear in FILE.
wait_for_log() { for _ in $(seq 50); do grep -q -- "$2" "$1" && return 0; sleep 0.2; done; return 1; }
finish() { [[ $failures == 0 ]] && echo "all checks passed" || echo "$failures check(s) failed"; exit $((failures > 0)); }
