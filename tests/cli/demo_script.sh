#!/usr/bin/env bash
# scripts/demo --dry-run names the Debian packages the program needs (a subset of scripts/setup's, without the
# tests' and peers' packages or optional features) and installs and builds nothing; --help describes it.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"

expect_rc 0 "scripts/demo --help" -- "$src/scripts/demo" --help
expect_contains "--dry-run" "the help names the dry run"
expect_contains "scripts/setup --program" "and says which packages it installs"

expect_rc 0 "scripts/demo --dry-run" -- "$src/scripts/demo" --dry-run
demo_out=$LAST_OUTPUT
expect_contains "setup: needs " "it lists the packages it needs"
expect_contains "build/apps/telemesh/telemesh" "and the program it builds"
if grep -q "setup: installing\|build: building\|Building CXX" <<<"$demo_out"; then
  fail "the dry run installed or built something"
else
  pass "the dry run installs and builds nothing"
fi
demo_pkgs=$(sed -n 's/^setup: needs [0-9]* Debian packages: //p' <<<"$demo_out" | tr ' ' '\n' | sed '/^$/d')
for p in cmake libeigen3-dev libtbb-dev libboost-dev libopus-dev libtinygltf-dev nodejs; do
  grep -qx "$p" <<<"$demo_pkgs" && pass "the demo installs $p" || fail "the demo's packages lack $p"
done
for p in libgtest-dev libbenchmark-dev clang python3-open3d libpcl-dev libavformat-dev libdraco-dev; do
  grep -qx "$p" <<<"$demo_pkgs" && fail "the demo installs $p, which only tests, peers or options need" ||
    pass "the demo leaves out $p"
done

# The full setup installs every package the demo does: one set of lists, the demo's a marked part of it.
expect_rc 0 "scripts/setup --dry-run" -- "$src/scripts/setup" --dry-run
all_pkgs=$(sed -n 's/^setup: needs [0-9]* Debian packages: //p' <<<"$LAST_OUTPUT" | tr ' ' '\n' | sed '/^$/d')
extra=$(comm -23 <(sort <<<"$demo_pkgs") <(sort <<<"$all_pkgs"))
[[ -z $extra && -n $demo_pkgs ]] && pass "scripts/setup installs all $(wc -l <<<"$demo_pkgs") of the demo's packages" ||
  fail "packages the demo installs but scripts/setup does not: $extra"
finish
