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
finish() { [[ $failures == 0 ]] && echo "all checks passed" || echo "$failures check(s) failed"; exit $((failures > 0)); }
