#!/usr/bin/env bash
# Bad input through the command line, one case per failure issue 4 lists: truncated or corrupt PNG, JPEG, PLY, PCD,
# MKV and XML, a missing frame, mismatched sizes, timestamps that go backwards, absurd header values (10^9 x 10^9).
# Each exits 1 with an error that names the file and the problem. (--skip-bad is in record_replay.sh.)
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
data=${TELEMESH_DATA:-$src/../shared/data}
seven=$data/7scenes_redkitchen_tsdf500
uva=$data/uva_kinect_person_360
mkv=$data/azure_kinect_1frame_pyk4a/recording.mkv

# Files written here by small generators (never copies of the shared data).
python3 - "$d" <<'PY'
import struct, sys, zlib
d = sys.argv[1]
def chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xffffffff)
def png16(w, h, rows):
    raw = b"".join(b"\0" + r for r in rows)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)) + \
        chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
good = png16(64, 48, [bytes(128)] * 48)
open(f"{d}/cut.png", "wb").write(good[: len(good) // 2])
# 10^9 x 10^9 in a valid IHDR with a correct CRC: refused before any allocation.
open(f"{d}/huge.png", "wb").write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 10**9, 10**9, 16, 0, 0, 0, 0))
                                  + chunk(b"IDAT", zlib.compress(b"\0" * 100)) + chunk(b"IEND", b""))
open(f"{d}/bad.jpg", "wb").write(b"\xff\xd8\xff\xe0" + b"\x00\x10JFIF\x00" + b"garbage" * 20)
ply = "ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
open(f"{d}/cut.ply", "wb").write(ply.encode() + b"\0" * 50)
open(f"{d}/huge.ply", "wb").write(ply.replace("vertex 100", "vertex 1000000000000").encode() + b"\0" * 50)
pcd = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {w}\nHEIGHT {h}\nPOINTS {n}\nDATA {enc}\n"
open(f"{d}/bad.pcd", "wb").write(pcd.format(w=3, h=1, n=3, enc="ascii").encode() + b"1 2 3\n4 five 6\n7 8 9\n")
open(f"{d}/huge.pcd", "wb").write(pcd.format(w=10**9, h=10**9, n=10**18, enc="binary").encode() + b"\0" * 64)
# A .depth.zst header claiming 10^9 x 10^9.
open(f"{d}/000000.depth.zst", "wb").write(b"TMDZ" + struct.pack("<HHIIf", 1, 1, 10**9, 10**9, 1000.0) + b"\x28\xb5\x2f\xfd" + b"\0" * 16)
PY

expect_rc 1 "truncated PNG" -- "$bin" info "$d/cut.png"
expect_contains "cut.png" "names the file"
expect_contains "PNG" "says it is a bad PNG"
expect_rc 1 "PNG header of 10^9 x 10^9" -- "$bin" info "$d/huge.png"
expect_contains "huge.png" "names the file"
expect_contains "1000000000" "and the absurd size"
expect_rc 1 "corrupt JPEG" -- "$bin" info "$d/bad.jpg"
expect_contains "bad.jpg" "names the file"
expect_contains "JPEG" "says it is a bad JPEG"
expect_rc 1 "truncated PLY" -- "$bin" info "$d/cut.ply"
expect_contains "cut.ply" "names the file"
expect_contains "truncated" "says it is truncated"
expect_rc 1 "PLY with 10^12 vertices in 50 bytes" -- "$bin" info "$d/huge.ply"
expect_contains "huge.ply" "names the file"
expect_rc 1 "corrupt ascii PCD" -- "$bin" info "$d/bad.pcd"
expect_contains "bad.pcd" "names the file"
expect_contains "five" "and the bad value"
expect_rc 1 "PCD header of 10^9 x 10^9" -- "$bin" info "$d/huge.pcd"
expect_contains "huge.pcd" "names the file"
expect_rc 1 "zstd depth header of 10^9 x 10^9" -- "$bin" info "$d/000000.depth.zst"
expect_contains "000000.depth.zst" "names the file"
expect_contains "1000000000 x 1000000000" "and the absurd size"

if [[ -f "$mkv" ]] && "$bin" --version | grep -q azure-kinect-mkv; then
  head -c 600000 "$mkv" > "$d/cut.mkv"
  expect_rc 1 "truncated Azure Kinect MKV" -- "$bin" info "$d/cut.mkv" --verify
  expect_contains "cut.mkv" "names the file"
  printf 'not a matroska file' > "$d/junk.mkv"
  expect_rc 1 "garbage MKV" -- "$bin" info "$d/junk.mkv"
  expect_contains "junk.mkv: not a readable Matroska file" "names the file and the problem"
else
  echo "skip MKV cases: no sample or no FFmpeg in this build"
fi

# .oni without OpenNI2 in the build says so; with it, a corrupt file is named.
printf 'not an oni file' > "$d/junk.oni"
expect_rc 1 "corrupt or unsupported .oni" -- "$bin" info "$d/junk.oni"
expect_contains "junk.oni" "names the file"
if "$bin" --version | grep -q openni2; then
  expect_contains "not a readable OpenNI2 .oni recording" "says it is not a recording"
  expect_rc 1 "openni2:// without a device" -- "$bin" replay openni2:// --frames 1
  expect_contains "openni2://" "names the device URI"
else
  expect_contains "this build has no OpenNI2 support" "says the build lacks OpenNI2"
fi

if [[ -d "$uva" ]]; then
  mkdir "$d/xml"
  for i in 0 1 2; do for s in .jpg _depth.png _mask.jpg _camera.xml; do ln -s "$uva/000000000$i$s" "$d/xml/"; done; done
  rm "$d/xml/0000000001_camera.xml"; head -c 300 "$uva/0000000001_camera.xml" > "$d/xml/0000000001_camera.xml"
  expect_rc 1 "truncated camera XML" -- "$bin" info "$d/xml"
  expect_contains "0000000001_camera.xml" "names the file"
else
  echo "skip XML case: uva_kinect_person_360 not found"
fi

if [[ -d "$seven" ]]; then
  mk7() { mkdir "$d/$1"; ln -s "$seven/camera-intrinsics.txt" "$d/$1/"; for i in 0 1 2 3; do
    for s in color.jpg depth.png pose.txt; do ln -s "$seven/frame-00000$i.$s" "$d/$1/"; done; done; }
  mk7 missing; rm "$d/missing/frame-000002.depth.png"
  expect_rc 1 "a missing frame" -- "$bin" info "$d/missing"
  expect_contains "frame-000002.depth.png" "names the missing file"
  mk7 sizes; rm "$d/sizes/frame-000001.depth.png"; cp "$d/cut.png" /dev/null
  python3 - "$d/sizes/frame-000001.depth.png" <<'PY'
import struct, sys, zlib
def chunk(k, b): return struct.pack(">I", len(b)) + k + b + struct.pack(">I", zlib.crc32(k + b) & 0xffffffff)
w, h = 320, 240
raw = b"".join(b"\0" + bytes(2 * w) for _ in range(h))
open(sys.argv[1], "wb").write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
                              + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
PY
  expect_rc 1 "a depth frame of another size" -- "$bin" info "$d/sizes" --verify --depth-frames 0
  expect_contains "frame-000001.depth.png" "names the file"
  expect_contains "320 x 240" "and the wrong size"
  mkdir "$d/tum"
  for i in 0 1 2; do ln -s "$seven/frame-00000$i.depth.png" "$d/tum/d$i.png"; ln -s "$seven/frame-00000$i.color.jpg" "$d/tum/c$i.jpg"; done
  printf '# depth\n1.00 d0.png\n1.10 d1.png\n1.05 d2.png\n' > "$d/tum/depth.txt"
  printf '# rgb\n1.00 c0.jpg\n1.05 c2.jpg\n1.10 c1.jpg\n' > "$d/tum/rgb.txt"
  expect_rc 1 "timestamps that go backwards" -- "$bin" info "$d/tum"
  expect_contains "depth.txt:4" "names the file and line"
  expect_contains "backwards" "and says the time goes backwards"
else
  echo "skip folder cases: 7scenes_redkitchen_tsdf500 not found"
fi
finish
