#!/usr/bin/env bash
# telemesh write-vectors: the committed test vectors (tests/vectors) are the encoder's real output (a fresh run
# writes the same bytes), and the C++ decoders decode every vector to what its .json says; a changed byte is caught.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
committed=$src/tests/vectors

expect_rc 0 "write-vectors into a fresh folder" -- "$bin" write-vectors --out "$d/v"
expect_contains "write-vectors:" "and says how many vectors it wrote"
# Opus's encoder picks SIMD code paths by CPU, so its packets (the audio vector and the recording that holds two)
# may differ by a few bits on another processor; those are checked by decoding them below, the rest byte for byte.
if diff -r -x README.md -x 'audio_opus.*' -x 'recording.*' "$committed" "$d/v" >"$d/diff" 2>&1; then
  pass "the fresh vectors equal tests/vectors byte for byte (Opus packets aside)"
else
  fail "the fresh vectors differ from tests/vectors: $(head -5 "$d/diff")"
fi
expect_rc 0 "a second run writes the same bytes" -- "$bin" write-vectors --out "$d/w"
if diff -r "$d/v" "$d/w" >/dev/null; then pass "the output is deterministic"; else fail "two runs differ"; fi

expect_rc 0 "the C++ decoders decode the committed vectors to their .json" -- "$bin" write-vectors --check --out "$committed"
expect_contains "decode to their .json" "and says so"
# One changed byte in a decoded array is caught.
python3 - "$d/v/mesh_meshopt_vertex.positions.f32" <<'PY'
import sys
p = sys.argv[1]
b = bytearray(open(p, 'rb').read()); b[5] ^= 0x40; open(p, 'wb').write(b)
PY
expect_rc 1 "--check fails when an array differs from the decoder's output" -- "$bin" write-vectors --check --out "$d/v"
expect_contains "mesh_meshopt_vertex.positions.f32 differs" "and names the file"

size=$(du -sb "$committed" | cut -f1)
if (( size < 1500000 )); then pass "tests/vectors holds $size bytes (< 1.5 MB)"; else fail "tests/vectors holds $size bytes"; fi
finish
