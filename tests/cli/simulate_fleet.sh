#!/usr/bin/env bash
# telemesh simulate fleet: two robots for two seconds write the fleet-log layout, readable by telemesh info, the
# same seed twice gives identical files, and bad options fail with a message naming them.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT

expect_rc 0 "simulate fleet --robots 2 --seconds 2" -- "$bin" simulate fleet --robots 2 --seconds 2 --camera-hz 2 \
  --out "$d/a" --preview "$d/sheet.png" --no-progress
for f in fleet.json gt/terrain.ply robot_0/lidar/000000.pcd robot_1/lidar/000019.pcd robot_0/cam0/000000.jpg \
         robot_1/cam2/000003.jpg robot_0/imu.csv robot_1/gps.csv robot_0/frames.csv robot_1/groundtruth.txt; do
  if [[ -s "$d/a/$f" ]]; then pass "$f written"; else fail "$f missing or empty"; fi
done
[[ -e "$d/a/robot_0/lidar/000020.pcd" ]] && fail "a 21st revolution in 2 s" || pass "20 revolutions in 2 s"
[[ -s "$d/sheet.png" ]] && pass "preview written" || fail "preview missing"
n=$(($(wc -l < "$d/a/robot_0/imu.csv") - 1)); [[ $n == 400 ]] && pass "400 IMU samples" || fail "$n IMU samples, expected 400"
n=$(($(wc -l < "$d/a/robot_0/gps.csv") - 1)); [[ $n == 10 ]] && pass "10 GPS fixes" || fail "$n GPS fixes, expected 10"
n=$(grep -c ',lidar,' "$d/a/robot_1/frames.csv"); [[ $n == 20 ]] && pass "frames.csv lists 20 scans" || fail "$n scans listed"

expect_rc 0 "info reads a Lidar PCD" -- "$bin" info "$d/a/robot_0/lidar/000005.pcd"
expect_contains "ring" "info lists the ring field"
expect_contains "label" "info lists the label field"
expect_rc 0 "info reads the labelled terrain mesh" -- "$bin" info "$d/a/gt/terrain.ply"
expect_rc 0 "info reads a robot trajectory" -- "$bin" info "$d/a/robot_0/groundtruth.txt"

expect_rc 0 "simulate terrain (one robot), same seed again" -- "$bin" simulate terrain --seconds 0.3 --camera-hz 2 \
  --out "$d/b" --no-progress
expect_rc 0 "simulate terrain again" -- "$bin" simulate terrain --seconds 0.3 --camera-hz 2 --out "$d/c" --no-progress
if diff -r "$d/b" "$d/c" >/dev/null; then pass "same seed: identical files"; else fail "same seed: files differ"; fi
[[ -d "$d/b/robot_1" ]] && fail "simulate terrain wrote a second robot" || pass "simulate terrain: one robot"

expect_rc 2 "--robots 0 is refused" -- "$bin" simulate fleet --robots 0 --out "$d/x"
expect_contains "robots" "the error names --robots"
finish
