#!/usr/bin/env bash
# telemesh's command line: version, help texts, exit codes, the demo.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
scratch=$(mktemp -d); trap 'rm -rf "$scratch"' EXIT

expect_rc 0 "--version" -- "$bin" --version
expect_contains "telemesh 0." "--version names the program and version"
expect_contains "features:" "--version lists the optional features"
hash=$(git -C "$src" rev-parse --short=12 HEAD 2>/dev/null || echo unknown)  # "-dirty" may follow
expect_contains "git $hash" "--version prints the git hash"

expect_rc 2 "no subcommand is a usage error" -- "$bin"
expect_rc 2 "unknown subcommand is a usage error" -- "$bin" frobnicate
expect_rc 2 "bad flag value is a usage error" -- "$bin" --threads -3 demo
expect_rc 2 "unknown bench suite is a usage error" -- "$bin" bench nope

# Every subcommand's --help shows each option with its default (CLI11 prints "=DEFAULT" after the type).
expect_rc 0 "--help" -- "$bin" --help
subcommands=$(sed -n '/^Subcommands:/,$p' <<<"$LAST_OUTPUT" | awk 'NR > 1 && NF {print $1}')
[[ -n "$subcommands" ]] && pass "--help lists subcommands" || fail "--help lists no subcommands"
for sub in $subcommands; do
  out=$("$bin" "$sub" --help 2>&1); rc=$?
  [[ $rc == 0 ]] || { fail "$sub --help exits $rc"; continue; }
  # A valued option must show "=DEFAULT" after its type or say "default:" in its description.
  missing=$(python3 "$(dirname "$0")/options_without_default.py" <<<"$out")
  if [[ -z "$missing" ]]; then pass "$sub --help gives every option's default"; else fail "$sub --help: options without a default: $missing"; fi
done

expect_rc 0 "demo --frames 2 runs and ends by itself" -- timeout 120 "$bin" demo --frames 2 --port 0 \
  --tiers minimal --mesh-out "$scratch/person.ply" --preview "$scratch/person.png"
expect_contains "median frame" "demo reports its frame time"
expect_contains "relay on http://127.0.0.1:" "demo says where its relay listens"
python3 - "$scratch/person.ply" "$scratch/person.png" <<'PY' && pass "demo wrote a person-sized mesh and its picture" || fail "demo mesh or picture wrong"
import struct, sys
d = open(sys.argv[1], "rb").read()
head = d[:d.index(b"end_header\n")].decode()
n = int(head.split("element vertex ")[1].split()[0])
assert n > 1000, n
assert open(sys.argv[2], "rb").read(8) == b"\x89PNG\r\n\x1a\n"
PY
expect_rc 2 "fleet map without --store is a usage error" -- "$bin" fleet map --serve
expect_contains "--store" "and names the missing option"
finish
