#!/usr/bin/env bash
# Every GLB variant telemesh reconstruct writes (each texture mode, per-frame surface methods)
# passes the Khronos glTF validator with 0 errors; its warnings and infos are printed. Skipped
# (exit 77) when node or the validator's npm folder (tools/gltf-validator, installed by
# scripts/setup) is missing.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
validator=$src/tools/gltf-validator
if ! command -v node >/dev/null || [[ ! -d $validator/node_modules/gltf-validator ]]; then
  echo "skipped: node or $validator/node_modules missing (scripts/setup installs them)"
  exit 77
fi
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
sim='sim://studio?rig=front-back&motion=wave'

files=()
for m in tsdf occupancy hoppe organized; do
  for t in none vertex views atlas; do
    [[ $m != tsdf && $m != hoppe && $t != none ]] && continue
    out=$d/$m-$t
    expect_rc 0 "reconstruct --method $m --texture $t --format glb" -- \
      "$bin" reconstruct "$sim" --frames 0:1 --method "$m" --texture "$t" --format glb --out "$out" --no-progress
    files+=("$out/mesh_000000.glb")
  done
done
# A static fusion of a recorded room (one mesh of many frames).
if "$bin" simulate room --frames 6 --out "$d/room" --no-progress >/dev/null 2>&1; then
  expect_rc 0 "static room as GLB" -- "$bin" reconstruct "$d/room" --static --voxel 0.02 --format glb --out "$d/static" --no-progress
  files+=("$(ls "$d"/static/*.glb | head -1)")
else
  fail "simulate room failed"
fi

for f in "${files[@]}"; do
  name=${f#"$d"/}
  if out=$(node "$validator/validate.js" "$f" 2>&1); then
    pass "$name: 0 validator errors"
  else
    fail "$name: validator errors"
  fi
  echo "$out" | sed 's/^/     /'
done
finish
